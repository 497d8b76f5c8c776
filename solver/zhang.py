"""Zhang's method run until it converges: ``cv2.calibrateCamera`` in rounds, each resumed from
the last answer, judged after each by a Gauss-Newton step of the whole problem (the view poses
eliminated), which also gives the standard deviations (OpenCV's formula).

Pure functions: no files, no printing. Used by :func:`armcal.solver.intrinsics.estimate_intrinsics`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

STD_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
#: Levenberg-Marquardt iterations of one ``cv2.calibrateCamera`` round; each later round
#: resumes from the last round's K and distortion (``CALIB_USE_INTRINSIC_GUESS``).
ROUND_ITERATIONS = 100
#: Most iterations over all rounds (the method's example needs about 300 from OpenCV's start).
MAX_ITERATIONS = 3000
#: Converged when a Gauss-Newton step from the answer moves no parameter by more than this in
#: the image, pixels (fx, fy, cx, cy directly; a distortion coefficient by its change times fx,
#: its shift of a point at normalised radius 1), or by more than CONVERGED_STD of its std.
#: OpenCV's converged answers measure ~1e-6 px.
CONVERGED_PX = 1e-3
CONVERGED_STD = 0.01


@dataclass(frozen=True)
class CalibrationRun:
    """What :func:`calibrate_until_converged` found.

    Attributes:
        K: (3, 3) camera matrix; dist: (5,) k1 k2 p1 p2 k3.
        rvecs, tvecs: per view, the board pose in the camera frame (rad, metres).
        rms_px: RMS corner distance over all points (OpenCV's return value), pixels.
        per_view_rms_px: (M,) the same per view, pixels.
        std: (9,) standard deviations of fx fy cx cy (px) and k1 k2 p1 p2 k3 (0 when held),
            OpenCV's formula (see :func:`intrinsics_step`).
        converged: the last check's step was within tolerance.
        rounds: ``calibrateCamera`` rounds run; iterations: iterations allowed over them.
        last_change_px: the last check's largest step (pixels, as CONVERGED_PX); worst: the
            parameter it moves most.
        fx_change_px: the last check's step of fx, pixels.
    """

    K: np.ndarray
    dist: np.ndarray
    rvecs: tuple
    tvecs: tuple
    rms_px: float
    per_view_rms_px: np.ndarray
    std: np.ndarray
    converged: bool
    rounds: int
    iterations: int
    last_change_px: float
    worst: str
    fx_change_px: float = 0.0


#: Intrinsic parameters in OpenCV's Jacobian order (after the view's rvec, tvec).
PARAM_NAMES = STD_NAMES


@dataclass(frozen=True)
class IntrinsicsStep:
    """A Gauss-Newton step of all parameters, reduced to the intrinsics (:func:`intrinsics_step`).

    Attributes:
        delta: (9,) the step of fx fy cx cy k1 k2 p1 p2 k3 (0 where held), pixels / unitless.
        std: (9,) standard deviations at the current point (0 where held).
        per_view_rms_px: (M,) RMS corner distance per view, pixels.
        rms_px: over all points, pixels.
    """

    delta: np.ndarray
    std: np.ndarray
    per_view_rms_px: np.ndarray
    rms_px: float


def intrinsics_step(object_points: list, image_points: list, K: np.ndarray,
                    dist: np.ndarray, rvecs, tvecs, free: np.ndarray) -> IntrinsicsStep:
    """The Gauss-Newton step of Zhang's least-squares problem at (K, dist, the view poses),
    reduced to the intrinsics by the Schur complement of the per-view pose blocks (O(views)),
    and the intrinsics' standard deviations there.

    The std follow ``calibrateCameraExtended``: ``sqrt(diag(inv(J'J))_intrinsics * sigma2)``
    with ``sigma2 = sum of squared residuals / (coordinates - free parameters)`` (equal to
    OpenCV's to 1e-5 relative on the method's example and the KUKA set); the marginal block of
    ``inv(J'J)`` is the inverse of the Schur complement, so no (9 + 6 views)^2 matrix is
    inverted (OpenCV's SVD of it takes 20-40 s at 400 views).

    Args:
        object_points, image_points: per view, (N, 3) board points (metres), (N, 1, 2) pixels.
        K: (3, 3); dist: (5,) k1 k2 p1 p2 k3; rvecs, tvecs: per view.
        free: (9,) bool, the parameters fitted (fx fy cx cy k1 k2 p1 p2 k3).
    """
    free = np.asarray(free, bool)
    dist = np.asarray(dist, float).reshape(-1)[:5]
    p = int(free.sum())
    S = np.zeros((p, p))
    g = np.zeros(p)
    ssr, n_points, per_view = 0.0, 0, []
    for obj, img, r, t in zip(object_points, image_points, rvecs, tvecs, strict=True):
        proj, J = cv2.projectPoints(np.asarray(obj, float), np.asarray(r, float),
                                    np.asarray(t, float), K, dist)
        res = (np.asarray(img, float).reshape(-1, 2) - proj.reshape(-1, 2)).reshape(-1)
        A, B = J[:, :6], J[:, 6:15][:, free]
        V_inv_At = np.linalg.solve(A.T @ A, A.T)          # (6, 2N)
        W = B.T @ A
        S += B.T @ B - W @ (V_inv_At @ B)
        g += B.T @ res - W @ (V_inv_At @ res)
        sq = float(res @ res)
        ssr += sq
        n_points += len(obj)
        per_view.append(np.sqrt(sq / len(obj)))
    d = 1.0 / np.sqrt(np.maximum(np.diag(S), 1e-300))      # Jacobi scaling: px vs unitless
    S_inv = d[:, None] * np.linalg.pinv(d[:, None] * S * d[None, :]) * d[None, :]
    delta, std = np.zeros(9), np.zeros(9)
    delta[free] = S_inv @ g
    dof = 2 * n_points - (p + 6 * len(object_points))
    sigma2 = ssr / dof if dof > 0 else 0.0
    std[free] = np.sqrt(np.maximum(np.diag(S_inv), 0.0) * sigma2)
    return IntrinsicsStep(delta, std, np.asarray(per_view), float(np.sqrt(ssr / n_points)))


def step_change_px(step: IntrinsicsStep, fx: float) -> tuple[float, str, bool]:
    """(largest change, its parameter, within tolerance) of ``step``: in pixels, fx fy cx cy
    directly and a distortion coefficient times ``fx`` (its shift at normalised radius 1);
    within tolerance when every parameter moves by at most CONVERGED_PX or CONVERGED_STD of its
    std."""
    scale = np.r_[np.ones(4), np.full(5, abs(float(fx)))]
    change = np.abs(step.delta) * scale
    within = bool(np.all(change <= np.maximum(CONVERGED_PX, CONVERGED_STD * step.std * scale)))
    worst = int(np.argmax(change))
    return float(change[worst]), PARAM_NAMES[worst], within


def calibrate_until_converged(object_points: list, image_points: list,
                              image_size: tuple[int, int], *, fix_k3: bool = True,
                              round_iterations: int = ROUND_ITERATIONS,
                              max_iterations: int = MAX_ITERATIONS) -> CalibrationRun:
    """``cv2.calibrateCamera`` in rounds of ``round_iterations`` until converged, each round
    after the first resumed from the last K and distortion (``CALIB_USE_INTRINSIC_GUESS``).

    After each round a Gauss-Newton step of the whole problem (:func:`intrinsics_step`) is
    computed; the answer has converged when that step moves no parameter by more than
    CONVERGED_PX pixels (or CONVERGED_STD of its std: :func:`step_change_px`). A round that
    stops at its cap is thus never taken for a minimum: OpenCV's start (principal point at the
    centre, no distortion) is far from a wide-angle lens's answer, and on the method's example
    one 100-iteration call stops at fx 1058 px where the minimum is 581 px (about 300
    iterations). After ``max_iterations`` the run returns with ``converged`` False.

    Args:
        object_points, image_points: per view, float32 (N, 3) board points (metres) and
            (N, 1, 2) pixels.
        image_size: (width, height), pixels.
        fix_k3: hold k3 at 0.
    """
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, int(round_iterations), 1e-12)
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    free = np.array([True] * 8 + [not fix_k3])
    K = dist = None
    rounds = 0
    while True:
        guess = cv2.CALIB_USE_INTRINSIC_GUESS if K is not None else 0
        _, K, dist, rvecs, tvecs = cv2.calibrateCamera(  # copies: OpenCV writes them in place
            object_points, image_points, image_size, None if K is None else K.copy(),
            None if dist is None else dist.copy(), flags=flags | guess, criteria=criteria)
        rounds += 1
        dist = np.asarray(dist, float).reshape(-1)[:5]
        step = intrinsics_step(object_points, image_points, K, dist, rvecs, tvecs, free)
        change, worst, converged = step_change_px(step, K[0, 0])
        if converged or (rounds + 1) * round_iterations > max_iterations:
            return CalibrationRun(K, dist, tuple(rvecs), tuple(tvecs), step.rms_px,
                                  step.per_view_rms_px, step.std, converged, rounds,
                                  rounds * int(round_iterations), change, worst,
                                  abs(float(step.delta[0])))
