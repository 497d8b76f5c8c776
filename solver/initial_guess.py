"""Starting point of the refinement: per-frame board poses by PnP, then closed-form hand-eye.

Every OpenCV closed-form method is run (``calibrateRobotWorldHandEye``: SHAH, LI;
``calibrateHandEye``: TSAI, PARK, HORAUD, ANDREFF, DANIILIDIS); each candidate's reprojection RMS
over every corner (nominal square size, robot poses as reported) is computed and the best is the
start. Never an identity start. Each method's result is kept (the benchmark compares them).

OpenCV's argument conventions, per setup (``X`` camera side, ``Y`` board side):

- ``calibrateHandEye(R_gripper2base, t_gripper2base, R_target2cam, t_target2cam)`` returns
  ``cam2gripper``. Eye-in-hand: pass ``T_base_tcp``; the result is ``T_tcp_camera``. Eye-to-hand:
  pass ``inv(T_base_tcp)`` (base -> gripper); the result is ``T_base_camera``. ``Y`` is then the
  rotation-averaged per-frame estimate.
- ``calibrateRobotWorldHandEye(R_world2cam, t_world2cam, R_base2gripper, t_base2gripper)`` solves
  ``cTw wTb = cTg gTb``. Eye-in-hand: ``base2gripper = inv(T_base_tcp)``, results
  ``T_board_base``, ``T_camera_tcp``. Eye-to-hand: ``base2gripper = T_base_tcp``, results
  ``T_board_tcp``, ``T_camera_base``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation
from scipy.special import gammaincinv

from armcal.core.errors import DegenerateDataError
from armcal.core.frames import Setup, board_mount_pose
from armcal.core.transforms import invert_T, make_T
from armcal.solver.problem import CalibrationProblem
from armcal.solver.residuals import corner_errors_px, make_layout, start_vector

HAND_EYE_METHODS = {
    "TSAI": cv2.CALIB_HAND_EYE_TSAI, "PARK": cv2.CALIB_HAND_EYE_PARK,
    "HORAUD": cv2.CALIB_HAND_EYE_HORAUD, "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
    "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
ROBOT_WORLD_METHODS = {"SHAH": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
                       "LI": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI}
METHODS = tuple(ROBOT_WORLD_METHODS) + tuple(HAND_EYE_METHODS)
MIN_CORNERS = 6


@dataclass(frozen=True)
class HandEyeCandidate:
    """One closed-form method's answer.

    Attributes:
        method: OpenCV method name (``"TSAI"`` ...).
        T_mount_camera, T_mount_board: (4, 4) camera-side and board-side transforms
            (docs/design.md, "Frames"); None when the method failed.
        rms_px: reprojection RMS over every corner (nominal square size, poses as reported).
        error: why the method failed, else None.
    """

    method: str
    T_mount_camera: np.ndarray | None
    T_mount_board: np.ndarray | None
    rms_px: float
    error: str | None = None


@dataclass(frozen=True)
class InitialGuess:
    """PnP board poses and the closed-form hand-eye candidates.

    Attributes:
        setup: the problem's setup.
        T_mount_camera, T_mount_board: (4, 4) the best candidate's transforms (metres).
        square_size: the nominal square size the poses were computed with (m).
        method: name of the best candidate.
        candidates: every method's :class:`HandEyeCandidate`, by name.
        T_camera_board: per usable frame id, the (4, 4) PnP board pose (nominal square size).
        pnp_rms_px: per usable frame id, the PnP reprojection RMS (px).
        corner_sigma_px: corner noise per coordinate estimated from the PnP residuals (median of
            the per-frame ``SSR / (2 n - 6)``), independent of the robot poses.
        usable_frames: indices (into ``problem.observations``) of the frames with a PnP pose.
        rejected_frames: ``(frame_id, reason)`` of frames without one.
    """

    setup: Setup
    T_mount_camera: np.ndarray
    T_mount_board: np.ndarray
    square_size: float
    method: str
    candidates: dict
    T_camera_board: dict
    pnp_rms_px: dict
    corner_sigma_px: float
    usable_frames: tuple[int, ...]
    rejected_frames: tuple[tuple[str, str], ...]


def board_pose(obj: np.ndarray, px: np.ndarray, intrinsics) -> tuple[np.ndarray, float, float]:
    """PnP pose ``T_camera_board`` (4, 4) of board points ``obj`` (N, 3) seen at ``px`` (N, 2).

    SQPnP, then Levenberg-Marquardt refinement (ITERATIVE when SQPnP fails). Returns the pose,
    the RMS pixel distance and the sum of squared residuals (px^2). Raises ``cv2.error`` or
    ``ValueError`` when no pose in front of the camera is found.
    """
    K, dist = intrinsics.K, intrinsics.dist
    best = None
    for flag in (cv2.SOLVEPNP_SQPNP, cv2.SOLVEPNP_ITERATIVE):
        ok, rvec, tvec = cv2.solvePnP(obj, px, K, dist, flags=flag)
        if not ok:
            continue
        rvec, tvec = cv2.solvePnPRefineLM(obj, px, K, dist, rvec, tvec)
        proj = cv2.projectPoints(obj, rvec, tvec, K, dist)[0].reshape(-1, 2)
        ssr = float(np.sum((proj - px) ** 2))
        T = make_T(cv2.Rodrigues(rvec)[0], tvec.ravel())
        if (T[:3, :3] @ obj.T + T[:3, 3:4])[2].min() > 0 and (best is None or ssr < best[2]):
            best = (T, float(np.sqrt(ssr / len(px))), ssr)
            break
    if best is None:
        raise ValueError("PnP found no pose with the board in front of the camera")
    return best


def _average_board_side(setup: Setup, T_mount_camera: np.ndarray, T_base_tcp: np.ndarray,
                        T_cb: np.ndarray) -> np.ndarray:
    """``T_mount_board`` averaged over frames given the camera side: (N, 4, 4) poses -> (4, 4)."""
    Ys = board_mount_pose(setup, T_mount_camera, T_base_tcp, T_cb)
    R = Rotation.from_matrix(Ys[:, :3, :3]).mean().as_matrix()
    return make_T(R, Ys[:, :3, 3].mean(axis=0))


def closed_form(setup: str, method: str, T_base_tcp: np.ndarray,
                T_camera_board: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X, Y) from OpenCV's closed-form ``method`` for (N, 4, 4) tool and board poses."""
    T_cb = np.asarray(T_camera_board, float)
    Rc, tc = list(T_cb[:, :3, :3]), list(T_cb[:, :3, 3:4])
    if method in ROBOT_WORLD_METHODS:
        B = invert_T(T_base_tcp) if setup == "eye-in-hand" else np.asarray(T_base_tcp, float)
        R_bw, t_bw, R_gc, t_gc = cv2.calibrateRobotWorldHandEye(
            Rc, tc, list(B[:, :3, :3]), list(B[:, :3, 3:4]), method=ROBOT_WORLD_METHODS[method])
        return invert_T(make_T(R_gc, t_gc.ravel())), invert_T(make_T(R_bw, t_bw.ravel()))
    G = np.asarray(T_base_tcp, float) if setup == "eye-in-hand" else invert_T(T_base_tcp)
    R_x, t_x = cv2.calibrateHandEye(list(G[:, :3, :3]), list(G[:, :3, 3:4]), Rc, tc,
                                    method=HAND_EYE_METHODS[method])
    X = make_T(R_x, t_x.ravel())
    if not np.all(np.isfinite(X)):  # a method that breaks down on these poses
        raise ValueError(f"{method}: non-finite result")
    return X, _average_board_side(setup, X, T_base_tcp, T_cb)


def chi2_median(dof: float) -> float:
    """Median of the chi-square distribution with ``dof`` degrees of freedom (scipy.stats'
    ``chi2.median``, without importing scipy.stats: 0.3 s of every command's start-up)."""
    return float(2.0 * gammaincinv(0.5 * dof, 0.5))


#: The closed-form methods see at most this many frames (picked for spread in pose): five of
#: them use every pair of frames, which grows as N^2. Measured on the 25-frame bench session:
#: the seven take 19 ms on 24 frames and 6 ms on 12, their starts' RMS differ by < 0.6 px and
#: the refined solutions agree to the last printed digit (bench_realistic, the real datasets);
#: a start needs no more.
MAX_CLOSED_FORM_FRAMES = 12


def spread_subset(T_base_tcp: np.ndarray, k: int) -> np.ndarray:
    """Indices of ``k`` of the (N, 4, 4) poses spread over position and orientation (farthest
    point sampling, 1 degree counted as 10 mm), in their original order; all when N <= k."""
    n = T_base_tcp.shape[0]
    if n <= k:
        return np.arange(n)
    R = T_base_tcp[:, :3, :3]
    p = T_base_tcp[:, :3, 3]

    def distance(i: int) -> np.ndarray:
        cos = np.clip((np.einsum("nij,ij->n", R, R[i]) - 1.0) / 2.0, -1.0, 1.0)
        return np.degrees(np.arccos(cos)) * 0.01 + np.linalg.norm(p - p[i], axis=1)

    chosen = [0]
    d = distance(0)
    for _ in range(k - 1):
        j = int(np.argmax(d))
        chosen.append(j)
        d = np.minimum(d, distance(j))
    return np.sort(np.array(chosen))


def initial_guess(problem: CalibrationProblem,
                  max_closed_form_frames: int | None = MAX_CLOSED_FORM_FRAMES,
                  warm: tuple[np.ndarray, np.ndarray] | None = None) -> InitialGuess:
    """PnP on every frame, all seven closed-form methods (on at most ``max_closed_form_frames``
    frames spread over the poses; None: all), each scored on every frame, and the best as the
    start. ``warm`` (``T_mount_camera``, ``T_mount_board``) skips the closed forms and starts
    there (cross-validation folds start from the full solution: the optimum does not depend on
    the start, the time does).

    Raises :class:`DegenerateDataError` when fewer than 3 frames have a PnP pose or every
    closed-form method fails.
    """
    obj_all = problem.board.corner_points()
    poses, rms, ssr_dof, usable, rejected = {}, {}, [], [], []
    need = min(MIN_CORNERS, problem.board.n_corners)  # a single tag has 4
    for i, o in enumerate(problem.observations):
        if o.corner_ids.size < need:
            rejected.append((o.frame_id, f"only {o.corner_ids.size} corners detected; PnP needs "
                                         f"at least {need}"))
            continue
        try:
            T, r, ssr = board_pose(obj_all[o.corner_ids], o.corners_px, problem.intrinsics)
        except (cv2.error, ValueError) as exc:
            rejected.append((o.frame_id, f"no board pose: {str(exc).splitlines()[0]}"))
            continue
        poses[o.frame_id], rms[o.frame_id] = T, r
        dof = max(2 * o.corner_ids.size - 6, 1)
        # the median of SSR / dof is sigma^2 only for many dof; a 4-corner frame (dof 2) is
        # put on that scale by chi2's own median (frames of 6+ corners as always)
        small = chi2_median(dof) / dof if o.corner_ids.size < MIN_CORNERS else 1.0
        ssr_dof.append(ssr / dof / small)
        usable.append(i)
    if len(usable) < 3:
        raise DegenerateDataError(f"only {len(usable)} frames have a board pose; at least 3 "
                                  "frames with rotations about two axes are needed")
    T_base_tcp = np.array([problem.observations[i].T_base_tcp for i in usable])
    T_cb = np.array([poses[problem.observations[i].frame_id] for i in usable])
    s0 = problem.board.square_size
    if warm is not None:
        return InitialGuess(problem.setup, np.asarray(warm[0], float),
                            np.asarray(warm[1], float), s0, "warm start", {}, poses, rms,
                            float(np.sqrt(np.median(ssr_dof))), tuple(usable), tuple(rejected))
    sub = spread_subset(T_base_tcp, max_closed_form_frames or len(usable))
    layout = make_layout(problem, usable)
    candidates = {}
    for method in METHODS:
        try:
            X, Y = closed_form(problem.setup, method, T_base_tcp[sub], T_cb[sub])
            if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
                raise ValueError("non-finite result")
            err = corner_errors_px(layout, start_vector(layout, X, Y, s0))
            candidates[method] = HandEyeCandidate(method, X, Y, float(np.sqrt(np.mean(err**2))))
        except (cv2.error, ValueError) as exc:
            candidates[method] = HandEyeCandidate(method, None, None, float("inf"),
                                                  str(exc).splitlines()[0])
    best = min(candidates.values(), key=lambda c: c.rms_px)
    if best.T_mount_camera is None or not np.isfinite(best.rms_px):
        raise DegenerateDataError("every closed-form hand-eye method failed; the robot poses "
                                  "and board poses do not determine the transforms")
    return InitialGuess(problem.setup, best.T_mount_camera, best.T_mount_board, s0, best.method,
                        candidates, poses, rms, float(np.sqrt(np.median(ssr_dof))),
                        tuple(usable), tuple(rejected))
