"""From a stored session to the solver's :class:`CalibrationProblem` (and back to frame names).

Intrinsics come from the session when it has them; otherwise they are estimated from the
session's own detections (OpenCV ``calibrateCamera``), and the result says so.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field

import numpy as np

from armcal.capture.store.provenance import solve_provenance
from armcal.capture.store.session import Session
from armcal.core.errors import ArmcalError, DegenerateDataError
from armcal.solver import (
    CalibrationProblem,
    Detection,
    Intrinsics,
    Observation,
    estimate_intrinsics,
    intrinsics_to_dict,
)


@dataclass(frozen=True)
class SessionProblem:
    """A problem built from a session, with where its parts came from.

    Attributes:
        problem: the solver's input (frames with a detected board only).
        intrinsics_source: ``"session"`` or ``"estimated"``.
        intrinsics_warnings: weaknesses of estimated intrinsics (empty for given ones).
        not_detected: frame id -> reason, for frames whose board was not found.
        content_hash: sha256 of what the solve depends on (board, intrinsics, frames' image
            hashes and poses): two sessions with the same hash solve identically.
        provenance: what the calibration file records under ``inputs`` so that validation can
            recognise the solve's frames and cell again (:mod:`armcal.capture.store.provenance`).
    """

    problem: CalibrationProblem
    intrinsics_source: str
    intrinsics_warnings: tuple[str, ...]
    not_detected: dict
    content_hash: str
    provenance: dict = field(default_factory=dict)


def image_size_of(session: Session) -> tuple[int, int]:
    """(width, height) of the session's images (the first frame's PNG header)."""
    return session.image_size(session.frames[0])


def content_hash(session: Session, intrinsics: Intrinsics | None) -> str:
    """sha256 over the board, the given intrinsics and every frame's image hash and pose."""
    payload = {
        "setup": session.header.setup, "board": session.header.board.to_dict(),
        "intrinsics": None if intrinsics is None else intrinsics_to_dict(intrinsics),
        "frames": [[f.id, f.image_sha256, np.round(f.T_base_tcp, 12).tolist()]
                   for f in session.frames],
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def build_problem(session: Session, detections: dict[str, Detection],
                  frame_ids: set[str] | None = None) -> SessionProblem:
    """The calibration problem of ``session`` (optionally only ``frame_ids``).

    Raises DegenerateDataError when the board was found in no frame.
    """
    frames = [f for f in session.frames if frame_ids is None or f.id in frame_ids]
    not_detected = {f.id: detections[f.id].reason or "board not found"
                    for f in frames if not detections[f.id].found}
    found = [f for f in frames if detections[f.id].found]
    if not found:
        raise DegenerateDataError(f"{session.path}: the board was not found in any of the "
                                  f"{len(frames)} frames; nothing to calibrate")
    warnings: tuple[str, ...] = ()
    if session.intrinsics is not None:
        intrinsics, source = session.intrinsics, "session"
    else:
        estimate = estimate_intrinsics([detections[f.id] for f in found], session.header.board,
                                       image_size_of(session))
        intrinsics, source, warnings = estimate.intrinsics, "estimated", estimate.warnings
        if not estimate.converged:  # a hand-eye solve from them would be a wrong answer
            unconverged = next((w for w in warnings if "did not converge" in w),
                               "the estimate did not converge")
            raise DegenerateDataError(
                f"{session.path}: intrinsics estimated from the frames: {unconverged}; give "
                "the camera's intrinsics with the session (armcal import --intrinsics), or "
                "add frames that tilt the board more")
    observations = tuple(
        Observation(f.id, f.T_base_tcp, detections[f.id].ids, detections[f.id].corners_px)
        for f in found)
    problem = CalibrationProblem(session.header.setup, session.header.board, intrinsics,
                                 observations)
    return SessionProblem(problem, source, warnings, not_detected,
                          content_hash(session, session.intrinsics),
                          solve_provenance(session, frames))


#: Frames each cross-validation fold must keep to solve (the solver's minimum).
MIN_TRAIN_FRAMES = 3


def cross_validation_folds(requested: int, n_frames: int) -> tuple[int, str | None]:
    """The folds to run for ``requested`` over ``n_frames`` used frames, and a note when that
    differs: every fold must leave at least ``MIN_TRAIN_FRAMES`` frames to solve on, so a small
    session gets fewer folds (or more, when that is what leaves enough) or none."""
    if requested <= 1:
        return 0, None
    k = min(requested, n_frames)
    while k <= n_frames and n_frames - math.ceil(n_frames / max(k, 1)) < MIN_TRAIN_FRAMES:
        k += 1
    if k > n_frames or k < 2:
        return 0, (f"cross-validation skipped: {n_frames} used frames leave fewer than "
                   f"{MIN_TRAIN_FRAMES} to solve on in each fold (it needs at least "
                   f"{MIN_TRAIN_FRAMES + 1})")
    if k != requested:
        return k, (f"cross-validation with {k} folds instead of {requested}: {n_frames} used "
                   f"frames")
    return k, None


def run_cross_validation(problem: CalibrationProblem, result, requested: int, seed: int,
                         ui) -> tuple[object | None, tuple[str, ...]]:
    """k-fold cross-validation as far as the session allows: (the solver's CrossValidation or
    None, notes for the calibration file's warnings). Too few frames reduce or skip it; folds
    that cannot be solved skip it with the reason; it never fails the solve."""
    from armcal.solver import cross_validate

    folds, note = cross_validation_folds(requested, len(result.used_frames))
    notes = (note,) if note else ()
    if folds < 2:
        return None, notes
    try:
        with ui.progress(f"{folds}-fold cross-validation"):
            return cross_validate(problem, result, folds=folds, seed=seed), notes
    except ArmcalError as exc:
        return None, (*notes, f"cross-validation skipped: {exc}")
