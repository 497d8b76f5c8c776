"""What ``armcal report`` shows, gathered: the session, its calibration file (docs/design.md)
and the cached detections loaded, every corner's prediction recomputed from the calibration, and
the validation on a session of fresh poses run (:func:`gather`). The report
(:mod:`armcal.capture.report`) only renders the :class:`ReportData` this returns.

Two predictions are kept per frame, both from the calibration file alone: *solve* applies the
robot pose correction the solve estimated for that frame (this reproduces the file's
``residuals.per_frame_rms_px``); *reported pose* uses the robot pose as recorded, which is what
a new frame, or ``armcal validate``, gets. Pixels (px), millimetres (mm), degrees (deg).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from armcal.capture.store.calibration_file import CalibrationFile, load_calibration
from armcal.capture.store.provenance import compatibility_problems
from armcal.capture.store.session import Session, load_session
from armcal.capture.workflows.detection import detect_session
from armcal.capture.workflows.problem import content_hash
from armcal.capture.workflows.validate import fresh_frames
from armcal.core.errors import InputError
from armcal.core.transforms import T_from_rotvec
from armcal.solver import (
    DEFAULT_THRESHOLDS,
    HandEye,
    Observation,
    PoseCorrection,
    ValidationReport,
    validate,
)


@dataclass
class FrameInfo:
    """One frame of a session as the report shows it (px, mm, deg, m)."""

    frame_id: str
    status: str                      # used, rejected, not detected, not in solve
    reason: str
    T_base_tcp: np.ndarray
    detected_px: np.ndarray          # (N, 2)
    ids: np.ndarray                  # (N,)
    predicted_px: np.ndarray         # (N, 2) from the reported pose (all ids when not detected)
    solve_px: np.ndarray | None      # (N, 2) with the solve's pose correction (used frames)
    rejected_mask: np.ndarray        # (N,) corners the solve rejected
    rms_file_px: float | None        # residuals.per_frame_rms_px from the file
    rms_solve_px: float | None       # recomputed from solve_px (non-rejected corners)
    rms_reported_px: float | None
    max_reported_px: float | None
    held_out_px: float | None        # cross-validation, when the frame was held out
    correction: tuple | None         # ((3,) mm, (3,) deg)
    depth_m: float
    tilt_deg: tuple[float, float, float]
    method: str = ""
    image_name: str | None = None    # the original image file's name (imported frames)


@dataclass
class ValidationInfo:
    """Validation on a session of fresh poses (``armcal validate``'s metrics)."""

    path: Path
    report: ValidationReport | None
    frames: list[FrameInfo]
    missing: list[str]
    note: str = ""
    session: Session | None = None   # the session validated on (its frames for the overlays)


@dataclass
class ReportData:
    """Everything :mod:`armcal.capture.report.html` renders."""

    session: Session
    calibration: CalibrationFile
    model: HandEye
    frames: list[FrameInfo]
    image_size: tuple[int, int]
    validation: ValidationInfo | None
    notes: list[str] = field(default_factory=list)
    coverage: float | None = None    # fraction of 40 px image cells holding a detected corner


def _rms(d: np.ndarray) -> float | None:
    d = np.asarray(d, float).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(d ** 2, axis=1)))) if len(d) else None


def _corrected_pose(T_base_tcp: np.ndarray, entry: PoseCorrection | None) -> np.ndarray | None:
    """Reported pose with the solve's correction ``T_reported @ E(rho, phi)``
    (:mod:`armcal.solver.problem`)."""
    if entry is None:
        return None
    rho = np.asarray(entry.translation_mm, float) / 1000.0
    phi = np.radians(np.asarray(entry.rotation_deg, float))
    return T_base_tcp @ T_from_rotvec(phi, rho)


def board_tilts_deg(T_camera_board: np.ndarray) -> tuple[float, float, float]:
    """Board tilt seen from the camera (deg): about the camera's y axis (left-right), about its
    x axis (up-down), and the angle between the board normal and the line of sight."""
    T = np.asarray(T_camera_board, float)
    n = T[:3, 2] if T[2, 2] >= 0 else -T[:3, 2]
    ray = T[:3, 3] / max(np.linalg.norm(T[:3, 3]), 1e-12)
    return (float(np.degrees(np.arctan2(n[0], n[2]))), float(np.degrees(np.arctan2(n[1], n[2]))),
            float(np.degrees(np.arccos(np.clip(abs(n @ ray), -1, 1)))))


def frame_info(model: HandEye, board, frame, det, *, status: str, reason: str,
               cal: CalibrationFile | None, rejected_ids=()) -> FrameInfo:
    """Predictions and errors of one frame under the calibration ``model`` (the file ``cal``
    gives the solve's pose corrections and residuals; None for a validation frame)."""
    T = np.asarray(frame.T_base_tcp, float)
    ids = np.asarray(det.ids, np.int64) if det.found else np.arange(board.n_corners)
    detected = np.asarray(det.corners_px, float).reshape(-1, 2) if det.found else np.zeros((0, 2))
    predicted = model.predict_corners(board, T, ids)
    mask = np.isin(ids, np.asarray(list(rejected_ids), np.int64)) if det.found else \
        np.zeros(0, bool)
    entry = cal.robot_pose_corrections.get(frame.id) if cal is not None else None
    T_fix = _corrected_pose(T, entry) if status == "used" else None
    solve_px = model.predict_corners(board, T_fix, ids) if T_fix is not None and det.found \
        else (predicted if status == "used" and det.found else None)
    keep = ~mask
    rms_solve = _rms((solve_px - detected)[keep]) if solve_px is not None else None
    d_rep = predicted - detected if det.found else np.zeros((0, 2))
    err = np.linalg.norm(d_rep[keep], axis=1) if det.found else np.zeros(0)
    per_frame = cal.residuals.per_frame_rms_px if cal is not None else {}
    held = cal.cross_validation.per_frame_held_out_rms_px \
        if cal is not None and cal.cross_validation is not None else {}
    T_cb = model.T_camera_board(T)
    centre = board.corner_points(model.square_size).mean(axis=0)
    depth = float((T_cb[:3, :3] @ centre + T_cb[:3, 3])[2])
    corr = None
    if entry is not None:
        corr = (tuple(entry.translation_mm.tolist()), tuple(entry.rotation_deg.tolist()))
    return FrameInfo(
        frame.id, status, reason, T, detected, ids, predicted, solve_px, mask,
        per_frame.get(frame.id), rms_solve, _rms(d_rep[keep]) if det.found else None,
        float(err.max()) if err.size else None, held.get(frame.id), corr, depth,
        board_tilts_deg(T_cb), det.method, frame.image_name)


def _statuses(cal: CalibrationFile) -> dict[str, tuple[str, str]]:
    out = {f: ("used", "") for f in cal.frames.used}
    for notes, status in ((cal.frames.rejected, "rejected"),
                          (cal.frames.not_detected, "not detected")):
        for note in notes:
            out[note.frame] = (status, note.reason)
    return out


def gather(session_dir: Path, calibration_path: Path | None = None,
           validation_session: Path | None = None, thresholds: dict | None = None) -> ReportData:
    """Load, detect (cached) and predict everything the report shows."""
    session_dir = Path(session_dir)
    session = load_session(session_dir)
    if not session.frames:
        raise InputError(f"{session_dir}: the session has no frames")
    cal_path = Path(calibration_path) if calibration_path else session_dir / "calibration.yaml"
    if not cal_path.is_file():
        raise InputError(f"{cal_path}: calibration file not found; run `armcal solve "
                         f"{session_dir}` first (or pass --calibration FILE)")
    cal = load_calibration(cal_path)
    if cal.setup != session.header.setup:
        raise InputError(f"{cal_path} is an {cal.setup} calibration but {session_dir} is an "
                         f"{session.header.setup} session")
    model = cal.hand_eye
    notes = list(session.warnings)
    _check_own_calibration(cal, session)
    detections = detect_session(session)
    statuses = _statuses(cal)
    rejected_points: dict[str, list[int]] = {}
    for note in cal.frames.rejected_points:
        rejected_points.setdefault(note.frame, []).append(int(note.corner))
    board = session.header.board
    frames = []
    for frame in session.frames:
        det = detections[frame.id]
        status, reason = statuses.get(frame.id, ("not in solve", ""))
        if not det.found and status != "not detected":
            reason = f"{reason}; board not found now: {det.reason}".strip("; ")
        frames.append(frame_info(model, board, frame, det, status=status, reason=reason,
                                 cal=cal, rejected_ids=rejected_points.get(frame.id, ())))
    first = session.read_image(session.frames[0])
    validation = _validation(cal, model, session_dir, validation_session, notes, thresholds)
    return ReportData(session, cal, model, frames, (int(first.shape[1]), int(first.shape[0])),
                      validation, notes)


def _check_own_calibration(cal: CalibrationFile, session: Session) -> None:
    """InputError (exit 2) unless ``cal`` was solved from ``session`` (the same session id, or
    the same content under another id) and fits its board, image size and cell: a report
    shows the frames of the solve, which another session does not have."""
    first = session.read_image(session.frames[0])
    problems = compatibility_problems(cal, session, (int(first.shape[1]), int(first.shape[0])))
    if cal.session_id and cal.session_id != session.header.session_id and \
            cal.inputs.get("session_content_hash") != content_hash(session, session.intrinsics):
        problems.insert(0, f"it was solved from another session ({cal.session_id}, this is "
                           f"{session.header.session_id})")
    if problems:
        raise InputError(f"{cal.where} is not the calibration of {session.path}: "
                         + "; ".join(problems) + "; pass --calibration with this session's own "
                         "calibration")


def _validation(cal: CalibrationFile, model, session_dir: Path, given: Path | None,
                notes: list[str], thresholds: dict | None = None) -> ValidationInfo | None:
    """Validation on ``given`` (errors are InputError) or on a ``validation`` session found
    beside or inside the session (errors become a note)."""
    if given is not None:
        return validation_info(cal, model, Path(given), thresholds)
    for candidate in (session_dir / "validation", session_dir.parent / "validation"):
        if (candidate / "session.yaml").is_file() and candidate.resolve() != \
                session_dir.resolve():
            try:
                return validation_info(cal, model, candidate, thresholds)
            except InputError as exc:
                notes.append(f"found {candidate} but could not validate on it: {exc}")
                return None
    return None


def validation_info(cal: CalibrationFile, model: HandEye, path: Path,
                    thresholds: dict | None = None) -> ValidationInfo:
    """``armcal validate``'s metrics (``thresholds``, default DEFAULT_THRESHOLDS) on the frames
    of ``path`` that the solve did not use, with per-frame predictions for the overlays."""
    session = load_session(path)
    fresh = fresh_frames(cal, session)
    detections = detect_session(session)
    observations, frames, missing = [], [], []
    for frame in fresh:
        det = detections[frame.id]
        if not det.found:
            missing.append(f"{frame.id} ({det.reason})")
            continue
        observations.append(Observation(frame.id, frame.T_base_tcp, det.ids, det.corners_px))
        frames.append(frame_info(model, session.header.board, frame, det, status="validation",
                                 reason="", cal=None))
    if not observations:
        raise InputError(f"{path}: no frame the solve did not use has a detected board "
                         f"({len(session.frames)} frames)")
    report = validate(model, session.header.board, observations,
                      dict(thresholds or DEFAULT_THRESHOLDS))
    return ValidationInfo(path, report, frames, missing, session=session)
