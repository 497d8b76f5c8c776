"""Validation before production: does a calibration predict the board on frames it never saw?

``validate_session`` is what ``armcal validate`` (and the demo) runs; ``drift_between`` compares
two calibrations of one cell. Both return typed results; the CLI prints them and turns a failed
verdict into exit code 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from armcal.capture.store.calibration_file import CalibrationFile, load_calibration
from armcal.capture.store.plan_config import ValidationConfig
from armcal.capture.store.provenance import check_compatible, refuse_seen
from armcal.capture.store.session import Session
from armcal.capture.workflows.detection import detect_with_progress, load_session_checked
from armcal.capture.workflows.ui import UI, SilentUI
from armcal.core.errors import InputError
from armcal.solver import DEFAULT_THRESHOLDS, DriftReport, Observation, ValidationReport, drift
from armcal.solver import validate as validate_frames


def thresholds_from(cfg_validation: ValidationConfig | None, rms_mm: float | None = None,
                    p95_mm: float | None = None, rms_px: float | None = None) -> dict:
    """Validation thresholds (``rms_mm``, ``p95_mm`` in mm, ``rms_px`` in px): the defaults,
    then the cell config's ``validation`` section (validated at load; None: no section), then
    the command line's (each ``None`` keeps the one before)."""
    limits = dict(DEFAULT_THRESHOLDS)
    for source in (cfg_validation.model_dump() if cfg_validation is not None else {},
                   {"rms_mm": rms_mm, "p95_mm": p95_mm, "rms_px": rms_px}):
        limits.update({key: float(value) for key, value in source.items() if value is not None})
    return limits


def fresh_frames(calibration: CalibrationFile, session: Session) -> list:
    """The frames of ``session`` that ``calibration`` can be validated on. InputError (exit 2)
    when the session is of another setup, board, image size or cell, or when any frame the
    solve did not list by id was nevertheless seen by it (the same image or picture, or the
    same pose and view, in whatever session: :mod:`armcal.capture.store.provenance`)."""
    calibration.check_session(session)
    check_compatible(calibration, session)
    frames = calibration.held_out_frames(session)
    refuse_seen(calibration, session, frames)
    return frames


def held_out_observations(calibration: CalibrationFile, session: Session, detections,
                          frames: list | None = None) -> tuple[list[Observation], list[str]]:
    """Observations of the session's frames that the calibration's solve did not see
    (``frames``, default :func:`fresh_frames`), and the frames among them whose board was not
    found (``"f0003 (reason)"``)."""
    observations, missing = [], []
    frames = fresh_frames(calibration, session) if frames is None else frames
    for frame in frames:
        det = detections[frame.id]
        if det.found:
            observations.append(Observation(frame.id, frame.T_base_tcp, det.ids,
                                            det.corners_px))
        else:
            missing.append(f"{frame.id} ({det.reason})")
    if not observations:
        raise InputError(
            f"{session.path}: no frame the solve did not use has a detected board "
            f"({len(session.frames)} frames, {len(session.frames) - len(frames)} seen by the "
            "solve); validate on a session of fresh poses (armcal validate --live, or capture "
            "one)")
    return observations, missing


@dataclass(frozen=True)
class ValidationOutcome:
    """A validation: the report (errors and verdict), the calibration, frames not detected."""

    report: ValidationReport
    calibration: CalibrationFile
    missing: tuple[str, ...]


def validate_session(calibration_path: Path, session_dir: Path, thresholds: dict | None = None,
                     ui: UI | None = None) -> ValidationOutcome:
    """Load, detect (cached), predict every held-out frame and compare with the thresholds."""
    ui = ui or SilentUI()
    calibration = load_calibration(calibration_path)
    session = load_session_checked(session_dir, ui)
    frames = fresh_frames(calibration, session)
    detections = detect_with_progress(session, ui)
    observations, missing = held_out_observations(calibration, session, detections, frames)
    for entry in missing:
        ui.warn(f"frame {entry}: board not found, not validated")
    report = validate_frames(calibration.hand_eye, session.header.board, observations,
                             thresholds)
    return ValidationOutcome(report, calibration, tuple(missing))


def drift_between(calibration: CalibrationFile, against: Path) -> DriftReport:
    """How far ``calibration`` is from an older calibration file of the same cell; InputError
    (exit 2) when the two cannot be of one camera in one cell (setup, image size, focal
    length, recorded cell: ``calibration_frames.different_cell_reasons``)."""
    from armcal.capture.store.calibration_frames import different_cell_reasons

    old = load_calibration(against)
    reasons = different_cell_reasons(calibration, old)
    if reasons:
        raise InputError(f"{against}: not a calibration of the same cell as {calibration.where} "
                         f"({'; '.join(reasons)}): drift between them means nothing")
    return drift(calibration.hand_eye, old.hand_eye)
