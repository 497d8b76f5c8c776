"""Before the solve: do the images belong to their robot poses?

Whatever the two unknown transforms are, the rotation between two robot poses and the rotation
between the board poses the camera sees in the same two frames have the same angle (both
setups: ``T_camera_board_i inv(T_camera_board_j)`` is conjugate to ``T_base_tcp_i
inv(T_base_tcp_j)``, or its inverse). So with each frame's board pose from PnP, every pair of
frames gives a check that needs no solution: ``|angle(tool i, j) - angle(board i, j)|``, a few
hundredths of a degree for correct pairs, tens of degrees for an image paired with another
frame's pose.

:func:`check_pairing` scores each frame by the median of its pair disagreements. When most
frames disagree (poses shuffled, or shifted by a row against the images) it raises
:class:`InputError` naming the frames, and says so when the poses fit the images shifted by one;
when a few disagree (one pose replaced) it warns, naming them, and leaves them to the solve's
outlier rejection. It never calls a well-detected frame unusable.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from armcal.capture.workflows.problem import SessionProblem
from armcal.core.errors import InputError
from armcal.solver.initial_guess import board_pose

#: Corners a frame needs for its board pose to be checked.
MIN_CORNERS = 6
#: A frame whose median disagreement (deg) exceeds this does not fit its pose.
DISAGREE_DEG = 3.0


@dataclass(frozen=True)
class PairingReport:
    """Per checked frame: its median disagreement (deg); the frames that disagree; the row
    shift (+1: each image's pose is one row later, -1: earlier) that fits, if one does."""

    scores_deg: dict
    disagreeing: tuple[str, ...]
    shift: int | None


#: Rows of the pairwise angle matrix computed at once (bounds the (rows, n, 3, 3) products).
ANGLE_BLOCK = 128


def _angles(Ts: list[np.ndarray]) -> np.ndarray:
    """(n, n) angles (deg) between the rotations of every pair of (4, 4) poses, with
    :func:`~armcal.core.transforms.rotation_angle_between`'s formula, vectorised (400
    frames: 80 000 pairs)."""
    R = np.array([np.asarray(T, float)[:3, :3] for T in Ts])
    n = len(R)
    A = np.zeros((n, n))
    for i0 in range(0, n, ANGLE_BLOCK):
        M = np.einsum("iba,jbc->ijac", R[i0:i0 + ANGLE_BLOCK], R)      # R_i^T R_j
        s = 0.5 * np.linalg.norm(np.stack([M[..., 2, 1] - M[..., 1, 2],
                                           M[..., 0, 2] - M[..., 2, 0],
                                           M[..., 1, 0] - M[..., 0, 1]], axis=-1), axis=-1)
        c = (np.trace(M, axis1=-2, axis2=-1) - 1.0) / 2.0
        A[i0:i0 + ANGLE_BLOCK] = np.degrees(np.arctan2(s, c))
    np.fill_diagonal(A, 0.0)
    return A


def _median_off_diagonal(E: np.ndarray) -> float:
    n = len(E)
    return float(np.median(E[~np.eye(n, dtype=bool)])) if n > 1 else 0.0


def pairing_report(sp: SessionProblem) -> PairingReport | None:
    """The scores of every frame with at least ``MIN_CORNERS`` corners and a board pose (None
    when fewer than 3 such frames: nothing to compare)."""
    problem = sp.problem
    points = problem.board.corner_points()
    ids, tool, board = [], [], []
    for obs in problem.observations:
        if len(obs.corner_ids) < MIN_CORNERS:
            continue
        try:
            T_cb, _, _ = board_pose(points[obs.corner_ids], obs.corners_px, problem.intrinsics)
        except (ValueError, cv2.error):  # no board pose: not a pairing fault
            continue
        ids.append(obs.frame_id)
        tool.append(obs.T_base_tcp)
        board.append(T_cb)
    if len(ids) < 3:
        return None
    A, B = _angles(tool), _angles(board)
    E = np.abs(A - B)
    n = len(ids)
    scores = {fid: float(np.median(np.delete(E[i], i))) for i, fid in enumerate(ids)}
    bad = tuple(fid for fid in ids if scores[fid] > DISAGREE_DEG)
    shift = None
    if len(bad) > n // 2:
        for s in (1, -1):
            idx = (np.arange(n) + s) % n
            if _median_off_diagonal(np.abs(A[np.ix_(idx, idx)] - B)) <= DISAGREE_DEG / 3:
                shift = s
    return PairingReport(scores, bad, shift)


def _names(frames, limit: int = 8) -> str:
    frames = list(frames)
    text = ", ".join(frames[:limit])
    return text + (f" (and {len(frames) - limit} more)" if len(frames) > limit else "")


def check_pairing(sp: SessionProblem, ui, where: str = "session") -> PairingReport | None:
    """Raise InputError when most frames disagree with their robot poses; warn (through
    ``ui``) about a few that do. Returns the report (None: too few frames to check)."""
    report = pairing_report(sp)
    if report is None or not report.disagreeing:
        return report
    n = len(report.scores_deg)
    bad = report.disagreeing
    worst = max(report.scores_deg[f] for f in bad)
    if len(bad) >= max(2, (n + 1) // 2):
        if report.shift is not None:
            how = ("the poses fit the images shifted by one row: each image's pose is in the "
                   f"row {'after' if report.shift > 0 else 'before'} its own (a missing or "
                   "extra row in the pose file?)")
        else:
            how = "the poses look shuffled against the images, or belong to other images"
        raise InputError(
            f"{where}: {len(bad)} of {n} frames detect the board well but disagree with their "
            f"robot poses (the rotation between frames differs from the robot's by up to "
            f"{worst:.1f} deg; correct pairs agree within {DISAGREE_DEG:g} deg): {how}; frames "
            f"{_names(bad)}")
    for fid in bad:
        ui.warn(f"frame {fid} detects the board well but disagrees with its robot pose (the "
                f"rotation to the other frames differs from the robot's by "
                f"{report.scores_deg[fid]:.1f} deg, median): a pose replaced or paired with "
                "another image? the solve's outlier rejection decides")
    return report
