"""Before the solve: do the images belong to their robot poses?

Whatever the two unknown transforms are, the rotation between two robot poses and the rotation
between the board poses the camera sees in the same two frames have the same angle (both
setups: ``T_camera_board_i inv(T_camera_board_j)`` is conjugate to ``T_base_tcp_i
inv(T_base_tcp_j)``, or its inverse). So with each frame's board pose from PnP, every pair of
frames gives a check that needs no solution: ``|angle(tool i, j) - angle(board i, j)|``, a few
hundredths of a degree for correct pairs, tens of degrees for an image paired with another
frame's pose.

:func:`check_pairing` scores each frame by the median of its pair disagreements. When a few
disagree (one pose replaced) it warns, naming them, and leaves them to the solve's outlier
rejection. When most disagree (poses shuffled, or shifted by a row against the images) the board
poses may instead be wrong: PnP depends on the intrinsics, and a focal length far off (an
estimate stopped before it converged: fx 1058 px where 581 px is right, on the method's example)
tilts every board pose. So before it refuses, the check asks the joint fit (:func:`joint_fit`: a
plain least-squares solve of all frames with the poses as given, intrinsics refined, then held):
when one fits within JOINT_FIT_FRACTION of the board's size in the image, the poses are not
shuffled, and the check only warns. Otherwise it raises :class:`InputError` naming the frames,
both checks' numbers, and the shift when the poses fit the images shifted by one. It never calls
a well-detected frame unusable.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from armcal.capture.workflows.problem import SessionProblem
from armcal.core.errors import ArmcalError, InputError
from armcal.solver import CalibrationProblem, board_pose

#: Corners a frame needs for its board pose to be checked.
MIN_CORNERS = 6
#: A frame whose median disagreement (deg) exceeds this does not fit its pose.
DISAGREE_DEG = 3.0
#: The joint fit explains the frames when its RMS (px) is within this fraction of the board's
#: median size in the image (the diagonal of its corners' bounding box), and at least
#: JOINT_FIT_MIN_PX. Measured: correct poses 0.05-0.1 % of the size (synthetic, intrinsics
#: refined from 30 % or 80 % off), 0.6 % on the method's example (0.84 px, from the
#: unconverged fx 1058); shuffled or shifted poses 20-74 %, or a fit that diverges.
JOINT_FIT_FRACTION = 0.05
JOINT_FIT_MIN_PX = 3.0


@dataclass(frozen=True)
class JointFit:
    """The joint fit's verdict on the pairing (:func:`joint_fit`).

    Attributes:
        fits: some fit explained every frame within ``limit_px``.
        rms_px: the best fit's corner RMS with the poses as given, pixels (None: none solved).
        limit_px: the RMS a fit must stay within, pixels.
        board_px: the board's median size in the image (:func:`board_size_px`), pixels.
        how: the best fit, ``"intrinsics refined"`` or ``"intrinsics held"`` ("" when none).
        fx_px: the best fit's focal length, pixels (None: none solved).
        failures: per fit that did not solve, what stopped it, in words.
    """

    fits: bool
    rms_px: float | None
    limit_px: float
    board_px: float
    how: str = ""
    fx_px: float | None = None
    failures: tuple[str, ...] = ()

    def limit(self) -> str:
        """The limit in words."""
        return (f"{self.limit_px:.1f} px ({JOINT_FIT_FRACTION:.0%} of the board's "
                f"{self.board_px:.0f} px in the image, at least {JOINT_FIT_MIN_PX:g} px)")

    def evidence(self) -> str:
        """One clause for a message: what the fits left."""
        failed = "; ".join(self.failures)
        if self.rms_px is None:
            return f"no joint fit with the poses as given solved ({failed})"
        text = (f"a joint fit with the poses as given leaves {self.rms_px:.1f} px RMS "
                f"({self.how}")
        return text + (f"; {failed})" if failed else ")")


@dataclass(frozen=True)
class PairingReport:
    """Per checked frame: its median disagreement (deg); the frames that disagree; the row
    shift (+1: each image's pose is one row later, -1: earlier) that fits, if one does; the
    joint fit's verdict when most frames disagreed (None: not asked)."""

    scores_deg: dict
    disagreeing: tuple[str, ...]
    shift: int | None
    joint: JointFit | None = None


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


def board_size_px(problem: CalibrationProblem) -> float:
    """Median over frames of the diagonal of the detected corners' bounding box, pixels."""
    sizes = [float(np.linalg.norm(np.ptp(np.asarray(o.corners_px, float), axis=0)))
             for o in problem.observations if len(o.corner_ids)]
    return float(np.median(sizes)) if sizes else 0.0


def joint_fit(problem: CalibrationProblem) -> JointFit:
    """Do the frames fit one calibration with their poses as given? A plain least-squares
    solve (poses exact, nothing rejected) with the intrinsics refined freely, which no focal
    length error stops; when that fails or does not fit, the same with them held. Shuffled
    poses fit neither (measured 120-225 px RMS, or refined focal lengths driven negative)."""
    from armcal.solver import SolveOptions, solve

    size = board_size_px(problem)
    limit = max(JOINT_FIT_MIN_PX, JOINT_FIT_FRACTION * size)
    best: JointFit | None = None
    failed: list[str] = []
    for how, refine in (("intrinsics refined", True), ("intrinsics held", False)):
        try:
            with np.errstate(all="ignore"):  # a shuffled set's fit may diverge on the way
                fit = solve(problem, SolveOptions(cost="plain", refine_intrinsics=refine))
        except (ArmcalError, ValueError, np.linalg.LinAlgError, cv2.error) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            failed.append(f"{how}: did not solve: {reason}")
            continue
        rms = float(fit.residuals.rms_reported_poses_px)
        found = JointFit(bool(np.isfinite(rms) and rms <= limit), rms, limit, size, how,
                         float(fit.hand_eye.intrinsics.K[0, 0]))
        if found.fits:
            return found
        if best is None or not rms >= best.rms_px:
            best = found
    if best is None:
        return JointFit(False, None, limit, size, failures=tuple(failed))
    return dataclasses.replace(best, failures=tuple(failed))


def _names(frames, limit: int = 8) -> str:
    frames = list(frames)
    text = ", ".join(frames[:limit])
    return text + (f" (and {len(frames) - limit} more)" if len(frames) > limit else "")


def check_pairing(sp: SessionProblem, ui, where: str = "session") -> PairingReport | None:
    """Raise InputError when most frames disagree with their robot poses and no joint fit of
    the frames explains them (:func:`joint_fit`); warn (through ``ui``) when one does (then the
    board poses, not the robot poses, are off), and about a few frames that disagree. Returns
    the report (None: too few frames to check)."""
    report = pairing_report(sp)
    if report is None or not report.disagreeing:
        return report
    n = len(report.scores_deg)
    bad = report.disagreeing
    worst = max(report.scores_deg[f] for f in bad)
    rotation = (f"{len(bad)} of {n} frames detect the board well but disagree with their robot "
                f"poses (the rotation between frames differs from the robot's by up to "
                f"{worst:.1f} deg; correct pairs agree within {DISAGREE_DEG:g} deg)")
    if len(bad) >= max(2, (n + 1) // 2):
        joint = joint_fit(sp.problem)
        report = dataclasses.replace(report, joint=joint)
        if joint.fits:
            ui.warn(f"pairing check: by the PnP board rotations {rotation}, yet one calibration "
                    f"fits all frames with the poses as given ({joint.how}: "
                    f"{joint.rms_px:.2f} px RMS, within {joint.limit()}; fx "
                    f"{joint.fx_px:.1f} px): the poses are paired right and the board poses "
                    f"are off, as PnP with the {sp.intrinsics_source} intrinsics (fx "
                    f"{sp.problem.intrinsics.K[0, 0]:.1f} px) makes them: are they far off?")
            return report
        if report.shift is not None:
            how = ("the poses fit the images shifted by one row: each image's pose is in the "
                   f"row {'after' if report.shift > 0 else 'before'} its own (a missing or "
                   "extra row in the pose file?)")
        else:
            how = "the poses look shuffled against the images, or belong to other images"
        raise InputError(
            f"{where}: {rotation}, and {joint.evidence()} where correct pairs fit within "
            f"{joint.limit()}: {how}; frames {_names(bad)}")
    for fid in bad:
        ui.warn(f"frame {fid} detects the board well but disagrees with its robot pose (the "
                f"rotation to the other frames differs from the robot's by "
                f"{report.scores_deg[fid]:.1f} deg, median): a pose replaced or paired with "
                "another image? the solve's outlier rejection decides")
    return report
