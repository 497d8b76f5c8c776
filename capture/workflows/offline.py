"""Offline use cases: import a session (:mod:`.importing`), estimate its intrinsics, solve it.

Each returns a typed result and reports through a :class:`~armcal.capture.workflows.ui.UI`;
none prints. The CLI (``armcal import``, ``intrinsics``, ``solve``) only parses and prints.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from armcal.capture.store.calibration_file import CalibrationFile, save_calibration
from armcal.capture.store.calibration_frames import FrameNames
from armcal.capture.store.session import software_versions
from armcal.capture.store.yaml_io import save_intrinsics
from armcal.capture.workflows.detection import detect_with_progress, load_session_checked
from armcal.capture.workflows.frame_names import frame_names_from
from armcal.capture.workflows.importing import import_images  # noqa: F401 (re-export)
from armcal.capture.workflows.mistakes import check_gross
from armcal.capture.workflows.pairing import check_pairing
from armcal.capture.workflows.problem import (
    SessionProblem,
    build_problem,
    cross_validation_folds,
    image_size_of,
    run_cross_validation,
)
from armcal.capture.workflows.ui import UI, SilentUI
from armcal.core.errors import ArmcalError, InputError
from armcal.core.workers import default_workers
from armcal.solver import (
    FACTORY_INTRINSICS_PRIOR,
    Analysis,
    DetectorSettings,
    Fit,
    IntrinsicsEstimate,
    SolveOptions,
    estimate_intrinsics,
)


@dataclass(frozen=True)
class IntrinsicsOutcome:
    """Intrinsics estimated from a session's detections, and where they were written."""

    estimate: IntrinsicsEstimate
    written_to: Path
    n_frames: int


def session_intrinsics(session_dir: Path, out: Path | None = None, *, force: bool = False,
                       ui: UI | None = None) -> IntrinsicsOutcome:
    """``armcal intrinsics``: estimate intrinsics from the session's own detections and write
    them (ROS camera_info layout) to ``out`` (default ``SESSION/intrinsics.yaml``)."""
    ui = ui or SilentUI()
    session = load_session_checked(session_dir, ui)
    target = Path(out) if out is not None else session.path / "intrinsics.yaml"
    if target == session.path / "intrinsics.yaml" and session.intrinsics is not None and not force:
        raise InputError(f"{target}: the session already has intrinsics; pass --force to "
                         "replace them or -o to write elsewhere")
    if not session.frames:
        raise InputError(f"{session_dir}: the session has no frames")
    detections = detect_with_progress(session, ui)
    found = [d for d in detections.values() if d.found]
    estimate = estimate_intrinsics(found, session.header.board, image_size_of(session))
    for message in estimate.warnings:
        ui.warn(message)
    save_intrinsics(target, estimate.intrinsics)
    return IntrinsicsOutcome(estimate, target, len(found))


#: ``SolveRequest.pose_model`` choices.
POSE_MODELS = ("auto", "corrections")


@dataclass(frozen=True)
class SolveRequest:
    """What ``armcal solve`` was asked for.

    Attributes:
        cost: robust (default), trimmed or plain.
        fix_square_size: keep the board file's square size.
        refine_intrinsics: refine the intrinsics jointly (None and True: yes: given ones under
            the factory prior of docs/method.md, "Intrinsics", estimated ones freely; False:
            hold them).
        n_bootstrap, seed, workers: bootstrap resamples, seed and worker processes (None: the
            cores this process may use, at most 8; the answer does not depend on it).
        robot_model: the arm preset (armcal.solver.priors.ROBOT_PRESETS).
        robot_sigma_mm, robot_sigma_deg: starting robot pose error per axis (None: the preset).
        estimate_robot_sigma: estimate the arm's error level from the data (default).
        square_size_tolerance: relative tolerance of the square size (None: the board file's,
            else 1 %).
        folds: k-fold cross-validation (0 or 1: off).
        pose_model: ``"auto"`` (default): the robot pose model, per-frame corrections or the
            poses as reported, is chosen by cross-validation (armcal.solver.model_choice; needs
            the robust or trimmed cost and cross-validation); ``"corrections"``: keep the
            per-frame corrections without comparing.
        bootstrap_method: ``"auto"`` (one Gauss-Newton step per resample; a full re-solve
            for the trimmed cost), ``"one-step"`` or ``"re-solve"``
            (armcal.solver.uncertainty.bootstrap).
        frame_ids: solve only these frames (None: all).
        out: where to write the calibration file (None: ``SESSION/calibration.yaml``);
            ``write`` False writes nothing (library use).
        frame_names, frame_config, frame_options: the ROS frame names the file is written
            under: ``frame_names`` (None: the defaults), then a cell config's ``frame_names``,
            then these (``base``, ``flange``, ``tcp``, ``camera_link``, ``camera_optical``,
            ``board``, ``link_to_optical``; None keeps).
    """

    cost: str = "robust"
    fix_square_size: bool = False
    refine_intrinsics: bool | None = None
    n_bootstrap: int = 100
    seed: int = 0
    workers: int | None = None
    robot_model: str = "ur"
    robot_sigma_mm: float | None = None
    robot_sigma_deg: float | None = None
    estimate_robot_sigma: bool = True
    square_size_tolerance: float | None = None
    folds: int = 5
    pose_model: str = "auto"
    bootstrap_method: str = "auto"
    frame_ids: frozenset[str] | None = field(default=None)
    out: Path | None = None
    write: bool = True
    frame_names: FrameNames | None = None
    frame_config: Path | None = None
    frame_options: dict = field(default_factory=dict)

    def target(self, session_dir: Path) -> Path:
        """The calibration file this request writes."""
        return Path(self.out) if self.out is not None else Path(session_dir) / "calibration.yaml"

    def __post_init__(self):
        if self.pose_model not in POSE_MODELS:
            raise InputError(f"pose model '{self.pose_model}': expected one of "
                             f"{', '.join(POSE_MODELS)}")
        from armcal.solver import BOOTSTRAP_METHODS

        if self.bootstrap_method not in BOOTSTRAP_METHODS:
            raise InputError(f"bootstrap method '{self.bootstrap_method}': expected one of "
                             f"{', '.join(BOOTSTRAP_METHODS)}")

    def options(self, intrinsics_estimated: bool) -> SolveOptions:
        """The solver's options for a session whose intrinsics were (not) estimated."""
        refine = self.refine_intrinsics is not False
        kwargs: dict = {"cost": self.cost, "fix_square_size": self.fix_square_size,
                        "refine_intrinsics": refine,
                        "intrinsics_prior": None if intrinsics_estimated or not refine
                        else FACTORY_INTRINSICS_PRIOR,
                        "robot_model": self.robot_model,
                        "estimate_robot_sigma": self.estimate_robot_sigma,
                        "square_size_tolerance": self.square_size_tolerance}
        if self.robot_sigma_mm is not None:
            kwargs["robot_sigma_translation_m"] = self.robot_sigma_mm / 1000.0
        if self.robot_sigma_deg is not None:
            kwargs["robot_sigma_rotation_rad"] = float(np.radians(self.robot_sigma_deg))
        return SolveOptions(**kwargs)


@dataclass(frozen=True)
class SolveOutcome:
    """A solved session: the calibration file's record (and where it was written: None when
    the request wrote nothing), the fit, its analysis, the problem the fit refers to."""

    calibration: CalibrationFile
    fit: Fit
    analysis: Analysis
    problem: SessionProblem
    written_to: Path | None = None


def solve_session(session_dir: Path, request: SolveRequest | None = None,
                  ui: UI | None = None) -> SolveOutcome:
    """Detect (cached), solve, refuse a gross fit naming the mistake (exit 2: wrong setup,
    inverted poses, quaternion order; :mod:`armcal.capture.workflows.mistakes`), hold or refine
    the priors, choose the pose model, bootstrap, cross-validate, analyse, and write the
    calibration file (``request.target``; nothing when ``request.write`` is False).

    BLAS runs on one thread throughout: every matrix here is small or tall and thin, and the
    OpenBLAS that OpenCV bundles, left multi-threaded, made the closed-form start 3.5x slower
    (its threads are woken for each small product; bench/bench_speed.py)."""
    from armcal.solver import single_threaded

    request = request or SolveRequest()
    names = frame_names_from(request.frame_names or FrameNames(), request.frame_config,
                             **request.frame_options)
    with single_threaded():
        outcome = _solve_session(session_dir, request, ui or SilentUI(), names)
    if not request.write:
        return outcome
    target = request.target(session_dir)
    save_calibration(target, outcome.calibration)
    return dataclasses.replace(outcome, written_to=target)


def _solve_session(session_dir: Path, request: SolveRequest, ui: UI,
                   names: FrameNames) -> SolveOutcome:
    from armcal.solver import analyse, bootstrap, hold_or_refine, jacobian_uncertainty, solve

    session = load_session_checked(session_dir, ui)
    if not session.frames:
        raise InputError(f"{session_dir}: the session has no frames")
    detections = detect_with_progress(session, ui)
    sp = build_problem(session, detections, request.frame_ids)
    check_pairing(sp, ui, str(session_dir))
    for message in sp.intrinsics_warnings:
        ui.warn(f"estimated intrinsics: {message}")
    options = request.options(sp.intrinsics_source == "estimated")
    with ui.progress("solving"):
        fit = solve(sp.problem, options)
    check_gross(sp.problem, fit, str(session_dir), session.header.setup)
    folds, _ = cross_validation_folds(request.folds, len(fit.used_frames))
    with ui.progress("square size and intrinsics: held at their priors or refined"):
        priors = hold_or_refine(sp.problem, fit, folds, request.seed)
    problem, fit, cv, notes, pose_model = _pose_model_and_cross_validation(
        sp.problem, priors.fit, request, ui)
    jac = jacobian_uncertainty(fit, seed=request.seed) if fit.covariance is not None else None
    boot = None
    if request.n_bootstrap > 0:
        workers = request.workers or default_workers()
        with ui.progress(f"bootstrap: {request.n_bootstrap} resamples on {workers} workers",
                         request.n_bootstrap) as update:
            try:
                boot = bootstrap(problem, fit, n_resamples=request.n_bootstrap,
                                 seed=request.seed, workers=workers, progress=update,
                                 method=request.bootstrap_method)
            except ArmcalError as exc:
                if jac is None:
                    raise
                notes = (*notes, f"{exc} (too few frames for resampling?): the error "
                         "bars are the Jacobian's")
    analysis = analyse(problem, fit, pose_model=pose_model, cross_validation=cv,
                       prior_decisions=priors.decisions,
                       priors_held_shift=priors.priors_held_shift,
                       extra_findings=notes + cross_validation_findings(cv, fit))
    inputs = {"session": str(Path(session_dir)), "session_id": session.header.session_id,
              "session_content_hash": sp.content_hash,
              "detector_settings": DetectorSettings().key(), "seed": request.seed,
              "bootstrap_resamples": request.n_bootstrap,
              "nominal_square_size_mm": sp.problem.board.square_size * 1000,
              "software": software_versions(), **sp.provenance}
    calibration = CalibrationFile.of_solve(
        fit, analysis, bootstrap=boot, jacobian=jac, inputs=inputs,
        intrinsics_source=sp.intrinsics_source, not_detected=sp.not_detected)
    # the TCP offset of the session's frame records, its cell, the frame names
    return SolveOutcome(calibration.with_session_facts(session, names), fit, analysis, sp)


def _pose_model_and_cross_validation(problem, fit: Fit, request: SolveRequest, ui):
    """(problem, fit, cross-validation, notes, pose-model choice): the robot pose model chosen
    by cross-validation when the request allows it (the fit and problem of the chosen model),
    else the solve as it is with its own cross-validation (and no choice)."""
    from armcal.solver import choose_pose_model

    compare = request.pose_model == "auto" and fit.cost != "plain"
    folds, note = cross_validation_folds(request.folds, len(fit.used_frames))
    if not compare or folds < 2:
        cv, notes = run_cross_validation(problem, fit, request.folds, request.seed, ui)
        if compare:  # asked for the choice, but it needs cross-validation: say what is used
            notes = (*notes, "robot pose model: per-frame corrections, not compared with the "
                     "poses as reported (that choice needs cross-validation: --folds 2 or "
                     "more and enough frames)")
        return problem, fit, cv, notes, None
    try:
        with ui.progress(f"robot pose model: {folds}-fold cross-validation of both"):
            choice = choose_pose_model(problem, fit, folds, request.seed)
    except ArmcalError as exc:
        cv, notes = run_cross_validation(problem, fit, request.folds, request.seed, ui)
        return problem, fit, cv, (*notes, f"robot pose model not compared: {exc}"), None
    ui.info(choice.note)
    notes = ((note,) if note else ()) + choice.findings
    return choice.problem, choice.fit, choice.cross_validation, notes, choice.record


#: Held-out RMS beyond this many times the in-sample RMS (and beyond HELD_OUT_MIN_PX) is
#: reported.
HELD_OUT_FACTOR = 3.0
HELD_OUT_MIN_PX = 0.5


def cross_validation_findings(cv, fit: Fit) -> tuple[str, ...]:
    """A warning when frames left out are predicted much worse than the fit's residual says."""
    if cv is None or not cv.in_sample_rms_px:
        return ()
    ratio = cv.held_out_rms_px / cv.in_sample_rms_px
    if ratio <= HELD_OUT_FACTOR or cv.held_out_rms_px <= HELD_OUT_MIN_PX:
        return ()
    return (f"frames left out of the solve are predicted to {cv.held_out_rms_px:.2f} px RMS, "
            f"{ratio:.0f} times the in-sample {cv.in_sample_rms_px:.2f} px (which is after the "
            "solve's per-frame pose corrections; with the poses as reported the fit is "
            f"{fit.residuals.rms_reported_poses_px:.2f} px): the arm's pose errors, not the "
            "corners, limit this calibration; judge it by validation on fresh poses",)
