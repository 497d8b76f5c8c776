"""What a solve returns: the answer and what is needed to re-solve or analyse it (:class:`Fit`).

``solve(problem, options) -> Fit`` (:mod:`armcal.solver.refine`). The diagnostics of a fit (the
observability report, findings, the start shift, the arm's error level, the pose-model choice)
are computed apart, by :func:`armcal.solver.analysis.analyse`.

The parts a calibration file shows are sections of it (:mod:`armcal.core.schema`): a field's
name is the file's key, its rounding a property of the field (docs/design.md, "Calibration
file").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from armcal.core.frames import Setup
from armcal.core.schema import stored
from armcal.solver.camera_model import Intrinsics
from armcal.solver.handeye import HandEye
from armcal.solver.priors import Priors
from armcal.solver.problem import SolveOptions
from armcal.solver.robot_sigma import RobotSigma

if TYPE_CHECKING:
    from armcal.solver.initial_guess import InitialGuess


@dataclass(frozen=True)
class Convergence:
    """How the final least-squares run went (keys of the file's ``solver`` section).

    Attributes:
        converged, message: the final run reported convergence; its message.
        cost: the cost minimised (``options.cost``).
        initial_method: closed-form method of the start.
        initial_cost, final_cost: of the final run, at its start and at the solution.
            ``robust``/``plain``: ``0.5 * sum(rho(r^2))`` with residuals in corner sigmas;
            ``trimmed``: the trimmed RMS in px.
        iterations: Jacobian evaluations over all runs; nfev: function evaluations.
    """

    converged: bool = stored()
    message: str = stored()
    cost: str = stored()
    initial_method: str = stored()
    initial_cost: float = stored(decimals=6)
    final_cost: float = stored(decimals=6)
    iterations: int = stored()
    nfev: int = stored(transient=True, default=0)


@dataclass(frozen=True)
class Residuals:
    """Reprojection error (px): the file's ``residuals``.

    Attributes:
        rms_px: RMS corner distance in sample: after the per-frame pose corrections
            (``poses_corrected``; else with the poses as reported), over the ``n_corners_used``
            of ``n_corners_total`` corners of the used frames it kept.
        p95_px: 95th percentile of the same corner distances (px).
        rms_reported_poses_px: over every corner of the used frames with the robot poses as
            reported (no corrections, nothing rejected): what a new frame sees at best.
        corner_sigma_px: the corner noise (px per coordinate) estimated from the residuals.
        per_frame_rms_px: used frame id -> RMS corner distance.
    """

    rms_px: float = stored(decimals=5)
    n_corners_used: int | None = stored(omit_none=True, default=None)
    n_corners_total: int | None = stored(omit_none=True, default=None)
    p95_px: float | None = stored(decimals=5, omit_none=True, default=None)
    rms_reported_poses_px: float | None = stored(decimals=5, omit_none=True, default=None)
    corner_sigma_px: float = stored(decimals=5, default=float("nan"))
    per_frame_rms_px: dict[str, float] = stored(decimals=4, default_factory=dict)
    poses_corrected: bool = stored(default=True)
    file_derived: ClassVar[tuple[str, ...]] = ("rms_px_is",)

    @property
    def rms_px_is(self) -> str | None:
        if self.n_corners_used is None:
            return None
        how = ("after the solve's per-frame robot pose corrections" if self.poses_corrected
               else "with the robot poses as reported (taken as exact)")
        return (f"in sample: {how}, over {self.n_corners_used} of {self.n_corners_total} "
                "corners of the used frames")

    @staticmethod
    def file_upgrade(data: dict) -> dict:
        """Files before ``poses_corrected`` said it only in the words of ``rms_px_is``."""
        if "poses_corrected" not in data:
            data["poses_corrected"] = "as reported" not in str(data.get("rms_px_is", ""))
        return data


@dataclass(frozen=True)
class FrameNote:
    """A frame listed with the reason (rejected, or no board detected)."""

    frame: str = stored()
    reason: str = stored()


@dataclass(frozen=True)
class CornerNote:
    """One corner of a frame left out of the solution, and why."""

    frame: str = stored()
    corner: int = stored()
    reason: str = stored()


@dataclass(frozen=True)
class FrameUse:
    """Which frames the solve used, rejected (with reasons), found no board in (filled in by
    the workflow that detected), and the corners it rejected: the file's ``frames``."""

    used: tuple[str, ...] = stored()
    rejected: tuple[FrameNote, ...] = stored(default=())
    not_detected: tuple[FrameNote, ...] = stored(default=())
    rejected_points: tuple[CornerNote, ...] = stored(default=())

    def seen(self) -> set[str]:
        """Ids of every frame the solve saw: used, rejected or without a detected board."""
        return set(self.used) | {n.frame for n in self.rejected + self.not_detected}


@dataclass(frozen=True)
class PoseCorrection:
    """What the solve thinks a reported tool pose was off by, in the reported tcp frame
    (``T_true = T_reported @ E``): mm and deg."""

    translation_mm: np.ndarray = stored(decimals=4, shape=(3,))
    rotation_deg: np.ndarray = stored(decimals=5, shape=(3,))

    @classmethod
    def of(cls, correction: np.ndarray) -> PoseCorrection:
        """From a (6,) correction ``(rho m, phi rad)``."""
        d = np.asarray(correction, float)
        return cls(d[:3] * 1000.0, np.degrees(d[3:]))


@dataclass(frozen=True)
class Fit:
    """Solution of a :class:`~armcal.solver.problem.CalibrationProblem`.

    The answer:
        hand_eye: both transforms ((4, 4), metres, ``p_a = T_a_b @ p_b``), the solved (or
            fixed) square size and the intrinsics used (refined when ``intrinsics_refined``).
        convergence, residuals, frames: see those types.
        parameters: (n,) solved parameters in ``parameter_names`` order (13 + intrinsics;
            rotations as rotation vectors, rad; the square size in m).
        covariance: (n, n) covariance of ``parameters`` from the Jacobian at the solution
            (robot pose corrections marginalised, scaled by the a-posteriori variance factor),
            or None; covariance_note: what it means, or why there is none.
        information: (k, k) information matrix ``J^T J`` of the free parameters (``free_names``),
            for the analysis of what the data determine, or None.

    The state a re-solve (bootstrap, cross-validation, the other pose model) starts from:
        options, priors, intrinsics_given (the problem's, before any refinement),
        square_size_fixed, intrinsics_refined;
        frame_indices: indices into ``problem.observations`` of the used frames; point_masks:
            per used frame, (N,) bool mask of its corners that were used;
        corrections_theta: (F, 6) per-frame robot pose corrections ``(rho m, phi rad)`` in
            ``frames.used`` order (zeros when the poses are taken as exact);
        corner_sigma_weight_px: corner noise (px per coordinate) used to weight the corners;
        robot_sigma: the arm's per-axis pose error used (None: poses taken as exact);
        robot_sigma_preset: the arm preset's, the starting point (None likewise);
        robot_sigma_estimated: the level was estimated from the data;
        robot_sigma_limited: that estimate hit its sanity range;
        arm_level: for a fit that takes the poses as exact, the arm's level the pose-correction
            model estimated, kept for the error bars' floor (armcal.solver.model_choice);
        tcp_centre_m: (3,) mean reported tool position of the used frames in base (m);
        initial_guess: the closed-form start (so that a second solve need not compute it).
        choice_covariance: (13, 13) spread of the choices the answer rests on (a group held at
            its prior, an alternative that predicts as well; :mod:`armcal.solver.prior_choice`),
            small-angle axes as the error bars', added to them; None: none.
    """

    hand_eye: HandEye
    convergence: Convergence
    residuals: Residuals
    frames: FrameUse
    parameters: np.ndarray
    parameter_names: tuple[str, ...]
    covariance: np.ndarray | None
    covariance_note: str
    options: SolveOptions
    frame_indices: tuple[int, ...]
    point_masks: tuple[np.ndarray, ...]
    corrections_theta: np.ndarray
    corner_sigma_weight_px: float
    square_size_fixed: bool
    intrinsics_refined: bool
    robot_sigma: RobotSigma | None = None
    robot_sigma_preset: RobotSigma | None = None
    robot_sigma_estimated: bool = False
    robot_sigma_limited: bool = False
    arm_level: RobotSigma | None = None
    priors: Priors | None = None
    intrinsics_given: Intrinsics | None = None
    tcp_centre_m: np.ndarray | None = None
    information: np.ndarray | None = field(default=None, repr=False)
    free_names: tuple[str, ...] = ()
    initial_guess: InitialGuess | None = field(default=None, repr=False, compare=False)
    choice_covariance: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def setup(self) -> Setup:
        return self.hand_eye.setup

    @property
    def cost(self) -> str:
        return self.convergence.cost

    @property
    def used_frames(self) -> tuple[str, ...]:
        return self.frames.used

    def pose_corrections(self) -> dict[str, PoseCorrection]:
        """Used frame id -> its estimated robot pose correction (mm, deg)."""
        return {fid: PoseCorrection.of(d)
                for fid, d in zip(self.frames.used, self.corrections_theta, strict=True)}
