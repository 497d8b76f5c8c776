"""What a fit means: the diagnostics of a :class:`~armcal.solver.fit.Fit`, computed apart from
the fit (as ROS-Industrial's industrial_calibration keeps ``analysis/`` apart from
``optimizations/``).

``analyse(problem, fit, ...) -> Analysis``: what the data determine (observability at the
solution), the findings a user must read, how far the answer moved from the closed-form start,
the arm's error level and floor, what the frames made of the square size's prior (and, for a
file, how given intrinsics moved). The pose-model choice and cross-validation
(:mod:`armcal.solver.model_choice`, :mod:`armcal.solver.cross_validation`) are computed by their
own modules and carried here.

Every part the calibration file shows is a section of it (:mod:`armcal.core.schema`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from armcal.core.schema import stored
from armcal.core.transforms import rotation_angle_between
from armcal.solver.arm_floor import floor_of
from armcal.solver.camera_model import Intrinsics
from armcal.solver.cross_validation import CrossValidation
from armcal.solver.findings import findings
from armcal.solver.fit import Fit
from armcal.solver.observability import ObservabilityReport, check_problem, information_report
from armcal.solver.prior_choice import PriorDecision
from armcal.solver.problem import CalibrationProblem


@dataclass(frozen=True)
class StartShift:
    """How far the camera moved from the closed-form start (mm, deg)."""

    moved_from_closed_form_start_mm: float = stored(decimals=4)
    moved_from_closed_form_start_deg: float = stored(decimals=5)


@dataclass(frozen=True)
class RobotErrorLevel:
    """The arm's pose error as the solve modelled it, per axis, one sigma (the file's
    ``robot_error``): the arm preset, whether the level was estimated from the frames, the
    level used, the common-mode floor added to the error bars, the largest per-frame
    correction. The preset's own level is ``solver.options.robot_sigma_*``."""

    model: str = stored()
    estimated_from_frames: bool = stored()
    translation_mm: float = stored(decimals=6)
    rotation_deg: float = stored(decimals=6)
    floor_translation_mm: float = stored(decimals=6)
    floor_rotation_deg: float = stored(decimals=6)
    max_correction_mm: float = stored(decimals=4)
    max_correction_deg: float = stored(decimals=5)
    file_derived: ClassVar[tuple[str, ...]] = ("meaning",)

    @property
    def meaning(self) -> str:
        return ("per-axis standard deviation of a reported tool pose; the floor (its part beyond "
                "the arm's repeatability, shared by nearby poses) is added to the error bars")


@dataclass(frozen=True)
class SquarePrior:
    """The square size's prior and what the frames made of it (mm; tolerance relative)."""

    nominal_mm: float = stored(decimals=6)
    tolerance: float | None = stored(decimals=6)
    solved_mm: float = stored(decimals=6)
    file_derived: ClassVar[tuple[str, ...]] = ("solved_minus_nominal_percent",)

    @property
    def solved_minus_nominal_percent(self) -> float:
        return round((self.solved_mm / self.nominal_mm - 1) * 100, 4)


@dataclass(frozen=True)
class IntrinsicsChange:
    """How the solve moved given intrinsics: fx, fy relative (%), cx, cy in px."""

    fx_percent: float = stored(decimals=4)
    fy_percent: float = stored(decimals=4)
    cx_px: float = stored(decimals=3)
    cy_px: float = stored(decimals=3)


@dataclass(frozen=True)
class PoseModelChoice:
    """Which robot pose model cross-validation chose, and both models' held-out RMS (px)."""

    chosen: str = stored()
    held_out_corrections_px: float = stored(decimals=4)
    held_out_reported_px: float | None = stored(decimals=4)


@dataclass(frozen=True)
class Verdict:
    """The calibration's verdict before validation (the calibration file's ``verdict``):
    ``status`` ``"ok"`` or ``"needs attention"`` (a parameter the frames pulled beyond
    3 prior sigmas was held: the answer is the prior's, the other one is named), and why;
    ``notes``: what the verdict says without needing attention (a refinement that moved the
    camera beyond 3 of its sigmas from the answer with its prior held)."""

    status: Literal["ok", "needs attention"] = stored()
    reasons: tuple[str, ...] = stored(default=())
    notes: tuple[str, ...] = stored(default=())

    @property
    def needs_attention(self) -> bool:
        return self.status != "ok"


#: A refinement that moves the camera by more than this many of its sigmas is named.
NAMED_SHIFT_SIGMAS = 3.0


def verdict_of(decisions: tuple[PriorDecision, ...],
               priors_held_shift: tuple[float, float | None] | None = None) -> Verdict:
    """Needs attention when a group was pulled beyond 3 prior sigmas; notes for refinements
    that moved the camera beyond NAMED_SHIFT_SIGMAS (each alone, or ``priors_held_shift``:
    all refined groups together, mm and sigma)."""
    reasons = tuple(f"{d.quantity}: {d.reason}" for d in decisions if d.pulled)
    notes = tuple(
        f"{d.quantity} refined: the camera is {d.camera_shift_mm:.1f} mm "
        f"({d.camera_shift_sigma:.1f} sigma) from the answer with it held at its prior; the "
        "frames determine it, but check the " + ("board's printed scale (measure a square)"
                                                if d.quantity == "square size" else
                                                "camera's intrinsics file")
        for d in decisions if d.decision == "refined" and d.camera_shift_sigma is not None
        and d.camera_shift_sigma > NAMED_SHIFT_SIGMAS)
    if not notes and priors_held_shift is not None and priors_held_shift[1] is not None \
            and priors_held_shift[1] > NAMED_SHIFT_SIGMAS:
        mm, sigma = priors_held_shift
        notes = (f"square size and intrinsics refined: together they put the camera {mm:.1f} mm "
                 f"({sigma:.1f} sigma) from the answer with both held at their priors; the "
                 "frames determine them, but check the board's printed scale and the camera's "
                 "intrinsics file",)
    return Verdict("needs attention" if reasons else "ok", reasons, notes)


@dataclass(frozen=True)
class Analysis:
    """The diagnostics of one fit.

    Attributes:
        observability: condition and weakly determined parameters at the solution.
        findings: what a user must read, one line each (docs/method.md, "Findings").
        start_shift: how far the camera moved from the closed-form start.
        robot_error: the arm's level and floor (None when the poses were taken as exact and
            no level was estimated).
        square_size_prior: the square's prior and solution (None when it was fixed).
        pose_model: the pose-model choice, when one was made.
        cross_validation: held-out error, when computed.
        prior_decisions: the square size and intrinsics held at their priors or refined, and
            why (:mod:`armcal.solver.prior_choice`).
        verdict: ok, or needs attention and why.
    """

    observability: ObservabilityReport | None
    findings: tuple[str, ...] = ()
    start_shift: StartShift | None = None
    robot_error: RobotErrorLevel | None = None
    square_size_prior: SquarePrior | None = None
    pose_model: PoseModelChoice | None = None
    cross_validation: CrossValidation | None = None
    prior_decisions: tuple[PriorDecision, ...] = ()
    verdict: Verdict = Verdict("ok")


def analyse(problem: CalibrationProblem, fit: Fit, *, pose_model: PoseModelChoice | None = None,
            cross_validation: CrossValidation | None = None,
            prior_decisions: tuple[PriorDecision, ...] = (),
            priors_held_shift: tuple[float, float | None] | None = None,
            extra_findings: tuple[str, ...] = ()) -> Analysis:
    """The diagnostics of ``fit`` (a solution of ``problem``); ``pose_model``,
    ``cross_validation``, ``prior_decisions`` and ``extra_findings`` come from the steps that
    computed them."""
    observability = observability_of(problem, fit)
    return Analysis(observability,
                    findings(fit) + geometry_findings(observability, fit)
                    + tuple(extra_findings), start_shift_of(fit), robot_error_of(fit),
                    square_prior_of(fit), pose_model, cross_validation, tuple(prior_decisions),
                    verdict_of(tuple(prior_decisions), priors_held_shift))


#: Board tilts (seen from the camera) spanning less than this let the focal length and the
#: square size trade against the camera's depth.
NARROW_TILT_DEG = 30.0


def tilt_span_deg(fit: Fit) -> float | None:
    """Largest angle (deg) between the board's normals seen from the camera in two used frames
    (the closed-form start's PnP poses); None without them."""
    guess = fit.initial_guess
    if guess is None:
        return None
    normals = np.array([guess.T_camera_board[f][:3, 2] for f in fit.frames.used
                        if f in guess.T_camera_board])
    if len(normals) < 2:
        return None
    return float(np.degrees(np.arccos(np.clip(normals @ normals.T, -1.0, 1.0).min())))


def geometry_findings(observability: ObservabilityReport, fit: Fit) -> tuple[str, ...]:
    """Weak geometry named with its number and the remedy."""
    span = tilt_span_deg(fit)
    if span is None or span >= NARROW_TILT_DEG:
        return ()
    return (f"the board's tilts seen from the camera span only {span:.0f} deg (tool rotations "
            f"up to {observability.max_rotation_deg:.0f} deg): the camera's depth trades off "
            "against the focal length and the square size; add poses that tilt the board "
            f"{NARROW_TILT_DEG:.0f} deg or more from the others",)
def observability_of(problem: CalibrationProblem, fit: Fit) -> ObservabilityReport:
    """The pre-solve checks on the fit's frames, with condition number and weakly determined
    parameters from the fit's information matrix."""
    base = check_problem(problem, frames=list(fit.frame_indices))
    if fit.information is None:
        return base
    return information_report(fit.information, fit.free_names, base)


def start_shift_of(fit: Fit) -> StartShift | None:
    guess = fit.initial_guess
    if guess is None:
        return None
    X, X0 = fit.hand_eye.T_mount_camera, guess.T_mount_camera
    return StartShift(float(np.linalg.norm(X[:3, 3] - X0[:3, 3]) * 1e3),
                      float(np.degrees(rotation_angle_between(X, X0))))


def robot_error_of(fit: Fit) -> RobotErrorLevel | None:
    """The arm's level (estimated or preset), its floor and the largest correction."""
    level = fit.robot_sigma
    if level is None:
        return None
    floor = floor_of(fit) or (0.0, 0.0)
    d = np.asarray(fit.corrections_theta, float).reshape(-1, 6)
    return RobotErrorLevel(
        fit.options.robot_model, bool(fit.robot_sigma_estimated), level.translation_m * 1e3,
        float(np.degrees(level.rotation_rad)), floor[0] * 1e3, float(np.degrees(floor[1])),
        float(np.linalg.norm(d[:, :3], axis=1).max() * 1e3) if d.size else 0.0,
        float(np.degrees(np.linalg.norm(d[:, 3:], axis=1).max())) if d.size else 0.0)


def square_prior_of(fit: Fit) -> SquarePrior | None:
    priors = fit.priors
    if priors is None:
        return None
    tol = None if priors.square_size_sigma_m is None else \
        priors.square_size_sigma_m / priors.square_size_m
    return SquarePrior(priors.square_size_m * 1e3, tol, fit.hand_eye.square_size * 1e3)


def intrinsics_change(given: Intrinsics, used: Intrinsics) -> IntrinsicsChange:
    """How ``used`` differs from ``given``."""
    Kg, Ku = given.K, used.K
    return IntrinsicsChange((Ku[0, 0] / Kg[0, 0] - 1) * 100, (Ku[1, 1] / Kg[1, 1] - 1) * 100,
                            float(Ku[0, 2] - Kg[0, 2]), float(Ku[1, 2] - Kg[1, 2]))
