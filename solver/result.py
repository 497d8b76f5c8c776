"""The outcome of a calibration solve (carries what is needed to recompute or re-solve it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from armcal.core.frames import Setup
from armcal.solver.camera_model import Intrinsics
from armcal.solver.handeye import HandEye
from armcal.solver.observability import ObservabilityReport
from armcal.solver.priors import Priors
from armcal.solver.problem import SolveOptions
from armcal.solver.robot_sigma import RobotSigma

if TYPE_CHECKING:
    from armcal.solver.initial_guess import InitialGuess


@dataclass(frozen=True)
class RejectedFrame:
    """A frame left out of the solution, and why (one line)."""

    frame_id: str
    reason: str


@dataclass(frozen=True)
class RejectedPoint:
    """A corner left out of the solution, and why (one line)."""

    frame_id: str
    corner_id: int
    reason: str


@dataclass(frozen=True)
class CalibrationResult:
    """Solution of a :class:`~solver.problem.CalibrationProblem`.

    Attributes:
        hand_eye: the answer: both transforms ((4, 4), metres, ``p_a = T_a_b @ p_b``), the
            solved (or fixed) square size and the intrinsics used (refined when
            ``intrinsics_refined``); ``hand_eye.transforms`` gives them under their names.
        converged: the final least-squares run reported convergence.
        message: its message.
        cost: the cost minimised (``options.cost``).
        initial_cost, final_cost: of the final run, at its start (the closed-form start, or the
            previous round's solution) and at the solution. ``robust``/``plain``:
            ``0.5 * sum(rho(r^2))`` with residuals in corner sigmas; ``trimmed``: the trimmed
            RMS in px.
        iterations, nfev: Jacobian and function evaluations over all runs.
        square_size_fixed: the square size was held at the board's nominal value.
        rms_px: RMS corner distance (px) over the used corners.
        per_frame_rms_px: used frame id -> RMS corner distance (px).
        used_frames: ids of the frames in the solution.
        rejected_frames, rejected_points: what was left out, with reasons.
        pose_corrections: used frame id -> (6,) estimated robot pose correction
            ``(rho m, phi rad)`` in the reported tcp frame (``T_true = T_reported @ E``); zeros
            when robot poses are taken as exact.
        corner_sigma_px: corner noise (px per coordinate) used to weight the corners.
        corner_sigma_posterior_px: the same estimated from the final residuals.
        robot_sigma_translation_m, robot_sigma_rotation_rad: robot pose sigmas used (None when
            robot poses are taken as exact; ``robot_sigma`` gives them as one value).
        parameters: (n,) solved parameters in ``parameter_names`` order: the global positions
            of :class:`~armcal.solver.state_index.StateIndex` (camera, board, square size (m),
            then the intrinsics (px, dist) when refined).
        parameter_names: names, e.g. ``T_base_camera.tx``; rotations are rotation vectors (rad).
        covariance: (n, n) covariance of ``parameters`` from the Jacobian at the solution (robot
            pose corrections marginalised, scaled by the a-posteriori variance factor), or None.
        covariance_note: what the covariance means, or why there is none.
        observability: condition and weakly determined parameters at the solution.
        initial_method: closed-form method of the start.
        options: the options used.
        frame_indices: indices (into ``problem.observations``) of the used frames.
        point_masks: per used frame, (N,) bool mask of its corners that were used.
        corrections_theta: (F, 6) ``pose_corrections`` as an array, in ``used_frames`` order.
        warnings: findings a user must see (arm error far above its preset, a square size
            pulled beyond its tolerance, strongly correlated scale, intrinsics moved by the
            data, ...), one line each.
        robot_sigma_preset: the starting robot pose sigmas (the arm preset's unless given).
        robot_sigma_estimated: the robot sigmas were estimated from the data.
        rms_reported_px: RMS corner distance (px) over every corner of the used frames with
            the robot poses as reported (no corrections, nothing rejected): what a new frame of
            this cell would see at best.
        n_corners_used, n_corners_total: corners behind ``rms_px`` and in the used frames.
        start_shift_mm, start_shift_deg: how far the camera moved from the closed-form start.
        priors: the square-size and intrinsics priors used (None: none).
        intrinsics_given: the intrinsics the problem came with (before any refinement).
        tcp_centre_m: (3,) mean reported tool position of the used frames in the base frame, m
            (where the arm worked: the pivot of its common-mode error).
        arm_level: per-axis pose error of the arm estimated by the pose-correction model, kept
            for the error bars' floor by a solution that takes the poses as exact
            (armcal.solver.model_choice); None otherwise.
        pose_model: how the robot poses were modelled, when it was chosen by
            cross-validation: ``{"chosen": "pose corrections" | "poses as reported",
            "held_out_corrections_px": ..., "held_out_reported_px": ...}``; None: not compared.
        initial_guess: the start the solve computed (closed forms and PnP poses), kept so that
            a second solve of the same frames (the exact-pose model) need not compute it again.
    """

    hand_eye: HandEye
    converged: bool
    message: str
    cost: str
    initial_cost: float
    final_cost: float
    iterations: int
    nfev: int
    square_size_fixed: bool
    intrinsics_refined: bool
    rms_px: float
    per_frame_rms_px: dict
    used_frames: tuple[str, ...]
    rejected_frames: tuple[RejectedFrame, ...]
    rejected_points: tuple[RejectedPoint, ...]
    pose_corrections: dict
    corner_sigma_px: float
    corner_sigma_posterior_px: float
    robot_sigma_translation_m: float | None
    robot_sigma_rotation_rad: float | None
    parameters: np.ndarray
    parameter_names: tuple[str, ...]
    covariance: np.ndarray | None
    covariance_note: str
    observability: ObservabilityReport | None
    initial_method: str
    options: SolveOptions
    frame_indices: tuple[int, ...]
    point_masks: tuple[np.ndarray, ...]
    corrections_theta: np.ndarray
    warnings: tuple[str, ...] = ()
    robot_sigma_preset: RobotSigma | None = None
    robot_sigma_estimated: bool = False
    rms_reported_px: float | None = None
    n_corners_used: int = 0
    n_corners_total: int = 0
    start_shift_mm: float = 0.0
    start_shift_deg: float = 0.0
    priors: Priors | None = None
    intrinsics_given: Intrinsics | None = None
    tcp_centre_m: np.ndarray | None = None
    arm_level: RobotSigma | None = None
    pose_model: dict | None = None
    initial_guess: InitialGuess | None = field(default=None, repr=False, compare=False)

    @property
    def setup(self) -> Setup:
        return self.hand_eye.setup

    @property
    def robot_sigma(self) -> RobotSigma | None:
        """The robot pose sigmas used, None when the robot poses were taken as exact."""
        if self.robot_sigma_translation_m is None:
            return None
        return RobotSigma(self.robot_sigma_translation_m, self.robot_sigma_rotation_rad)
