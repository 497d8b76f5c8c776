"""Camera intrinsics from board detections (Zhang's method, ``cv2.calibrateCamera`` run until it
converges, with OpenCV's standard deviations), and the ROS ``camera_info`` mapping
(docs/design.md, "Intrinsics file").

Pure functions: no files, no printing. Pixels: (0, 0) is the centre of the top-left pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from armcal.core.errors import DegenerateDataError, InputError
from armcal.core.transforms import make_T
from armcal.solver.board import BoardSpec
from armcal.solver.camera_model import Intrinsics
from armcal.solver.detection.types import Detection

#: Below these, :func:`estimate_intrinsics` adds a warning.
MIN_GOOD_FRAMES = 10
MIN_GOOD_COVERAGE = 0.5
MIN_GOOD_TILT_SPREAD_DEG = 20.0
#: Coverage grid (cells across, cells down).
COVERAGE_GRID = (10, 10)
#: Fewest corners a frame needs to enter the fit.
MIN_FRAME_CORNERS = 6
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
class IntrinsicsEstimate:
    """Result of :func:`estimate_intrinsics`.

    Attributes:
        intrinsics: the fitted camera, with ``rms_px`` (RMS corner reprojection error over all
            used corners, pixels) and ``std`` (standard deviations of fx, fy, cx, cy, k1, k2,
            p1, p2, k3 from OpenCV, pixels / unitless; 0 for a fixed parameter) filled in.
        used_frames: indices into the detections list of the frames that entered the fit.
        per_frame_rms_px: (M,) RMS reprojection error of each used frame, pixels.
        T_camera_board: the M board poses in the camera frame from the fit, (4, 4), metres.
        coverage: fraction of the COVERAGE_GRID image cells that hold at least one corner.
        tilt_spread_deg: largest angle between the board normals of two used frames, degrees.
        warnings: one line per weakness of the data, and one when the fit did not converge
            (empty when none).
        converged: a round resumed from the answer moved no parameter by more than
            CONVERGED_PX (False: MAX_ITERATIONS were spent first; a warning says so).
        iterations: Levenberg-Marquardt iterations allowed over the rounds run
            (``rounds * ROUND_ITERATIONS``; OpenCV stops a round early when its step is tiny).
        last_change_px: the last round's largest parameter change, pixels (as CONVERGED_PX).
    """

    intrinsics: Intrinsics
    used_frames: tuple[int, ...]
    per_frame_rms_px: np.ndarray
    T_camera_board: tuple[np.ndarray, ...]
    coverage: float
    tilt_spread_deg: float
    warnings: tuple[str, ...] = ()
    converged: bool = True
    iterations: int = 0
    last_change_px: float = 0.0


def _usable(det: Detection, board: BoardSpec) -> bool:
    if not det.found or det.ids.size < MIN_FRAME_CORNERS:
        return False
    pts = board.corner_points()[det.ids][:, :2]
    centred = pts - pts.mean(axis=0)
    # collinear corners (a single row) do not fix a homography
    return bool(np.linalg.svd(centred, compute_uv=False)[1] > 1e-6 * board.square_size)


def coverage_of(corners: list[np.ndarray], image_size: tuple[int, int],
                grid: tuple[int, int] = COVERAGE_GRID) -> float:
    """Fraction of a ``grid`` (cells across, down) over the image holding >= 1 corner pixel."""
    width, height = image_size
    hit = np.zeros((grid[1], grid[0]), bool)
    for c in corners:
        cx = np.clip((c[:, 0] + 0.5) * grid[0] / width, 0, grid[0] - 1).astype(int)
        cy = np.clip((c[:, 1] + 0.5) * grid[1] / height, 0, grid[1] - 1).astype(int)
        hit[cy, cx] = True
    return float(hit.mean())


def _tilt_spread_deg(rvecs) -> float:
    normals = np.array([cv2.Rodrigues(np.asarray(r, dtype=float))[0][:, 2] for r in rvecs])
    cos = np.clip(normals @ normals.T, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos.min())))


def estimate_intrinsics(detections: list[Detection], board: BoardSpec,
                        image_size: tuple[int, int], *, fix_k3: bool = True,
                        square_size: float | None = None) -> IntrinsicsEstimate:
    """Fit K and OpenCV distortion (k1 k2 p1 p2 k3) to the corners of several views, iterated
    until converged (:func:`calibrate_until_converged`); a fit that has not converged after
    MAX_ITERATIONS says so (``converged`` False and a warning naming the iterations and the
    step still pending).

    Args:
        detections: one per image; frames not found or with fewer than MIN_FRAME_CORNERS
            (or collinear) corners are skipped.
        board: the board; corner ``ids`` map to ``board.corner_points()``.
        image_size: (width, height) in pixels.
        fix_k3: hold k3 at 0 (default: with ordinary lenses and a few dozen views a free k3
            mostly fits noise).
        square_size: metres, overrides the board's nominal size (it scales only the board
            poses, not the intrinsics).
    Returns:
        :class:`IntrinsicsEstimate`.
    Raises:
        DegenerateDataError: fewer than 3 usable frames.
        InputError: a bad image size.
    """
    width, height = (int(v) for v in image_size)
    if width <= 0 or height <= 0:
        raise InputError(f"estimate_intrinsics: image_size must be positive (width, height), "
                         f"got {image_size!r}")
    used = [i for i, d in enumerate(detections) if _usable(d, board)]
    if len(used) < 3:
        raise DegenerateDataError(
            f"intrinsics need at least 3 frames with >= {MIN_FRAME_CORNERS} non-collinear "
            f"corners, got {len(used)} of {len(detections)}")
    pts_board = board.corner_points(square_size)
    object_points = [pts_board[detections[i].ids].astype(np.float32) for i in used]
    image_points = [detections[i].corners_px.astype(np.float32).reshape(-1, 1, 2) for i in used]
    run = calibrate_until_converged(object_points, image_points, (width, height),
                                    fix_k3=fix_k3, round_iterations=ROUND_ITERATIONS,
                                    max_iterations=MAX_ITERATIONS)
    K, dist, rvecs, tvecs, rms = run.K, run.dist, run.rvecs, run.tvecs, run.rms_px
    intr = Intrinsics(width, height, K, dist, rms_px=rms,
                      std={name: float(v) for name, v in zip(STD_NAMES, run.std, strict=True)})

    corners = [detections[i].corners_px for i in used]
    coverage = coverage_of(corners, (width, height))
    spread = _tilt_spread_deg(rvecs)
    warnings = []
    if len(used) < MIN_GOOD_FRAMES:
        warnings.append(f"only {len(used)} usable frames (>= {MIN_GOOD_FRAMES} recommended)")
    if coverage < MIN_GOOD_COVERAGE:
        warnings.append(f"corners cover {100 * coverage:.0f} % of the image "
                        f"(>= {100 * MIN_GOOD_COVERAGE:.0f} % recommended); distortion towards "
                        "the uncovered edges is extrapolated")
    if spread < MIN_GOOD_TILT_SPREAD_DEG:
        warnings.append(f"board orientations span only {spread:.1f} deg "
                        f"(>= {MIN_GOOD_TILT_SPREAD_DEG:.0f} deg recommended); focal length "
                        "is poorly determined")
    if not run.converged:
        fx_too = f" and fx by {run.fx_change_px:.3g} px" if run.worst != "fx" else ""
        warnings.append(
            f"the fit did not converge: after {run.iterations} Levenberg-Marquardt iterations "
            f"({run.rounds} round{'s' if run.rounds != 1 else ''} of {ROUND_ITERATIONS}) a "
            f"Gauss-Newton step from the answer would still move {run.worst} by "
            f"{run.last_change_px:.3g} px{fx_too} (converged: below {CONVERGED_PX:g} px or "
            f"{CONVERGED_STD:.0%} of its std); fx {K[0, 0]:.1f} px, RMS {rms:.3f} px are not a "
            "minimum: give intrinsics from a separate calibration with more views")
    poses = tuple(make_T(cv2.Rodrigues(np.asarray(r, dtype=float))[0], np.asarray(t).reshape(3))
                  for r, t in zip(rvecs, tvecs, strict=True))
    return IntrinsicsEstimate(intr, tuple(used), run.per_view_rms_px, poses, coverage, spread,
                              tuple(warnings), run.converged, run.iterations, run.last_change_px)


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


# --- ROS camera_info mapping (docs/design.md, "Intrinsics file") ---------------------------

def intrinsics_to_dict(intr: Intrinsics) -> dict:
    """The ROS ``camera_info`` YAML mapping of ``intr`` (plain Python types).

    Keys: image_width, image_height, camera_name, camera_matrix, distortion_model (plumb_bob,
    or rational_polynomial for 8 coefficients), distortion_coefficients, rectification_matrix
    (identity), projection_matrix (``getOptimalNewCameraMatrix`` with alpha 0, as ROS
    camera_calibration writes for a mono camera), and, when estimated, ``rms_px`` and ``std``.
    """
    dist = np.asarray(intr.dist, dtype=float).reshape(-1)
    if dist.size not in (4, 5, 8):
        raise InputError(f"intrinsics: ROS camera_info holds 4, 5 or 8 distortion coefficients, "
                         f"got {dist.size}")
    new_K, _ = cv2.getOptimalNewCameraMatrix(intr.K, dist, (intr.width, intr.height), 0.0)
    P = np.hstack([new_K, np.zeros((3, 1))])
    d = {
        "image_width": int(intr.width),
        "image_height": int(intr.height),
        "camera_name": "camera",
        "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in intr.K.reshape(-1)]},
        "distortion_model": "rational_polynomial" if dist.size == 8 else "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": int(dist.size),
                                    "data": [float(v) for v in dist]},
        "rectification_matrix": {"rows": 3, "cols": 3,
                                 "data": [float(v) for v in np.eye(3).reshape(-1)]},
        "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in P.reshape(-1)]},
    }
    if intr.rms_px is not None:
        d["rms_px"] = float(intr.rms_px)
    if intr.std is not None:
        d["std"] = {str(k): float(v) for k, v in intr.std.items()}
    return d


def _number(value, where: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: '{key}' must hold numbers, got {value!r}")
    if not np.isfinite(value):
        raise InputError(f"{where}: '{key}' holds a non-finite number {value!r}")
    return float(value)


def _matrix(d: dict, key: str, where: str, shape: tuple[int, int] | None) -> np.ndarray:
    """A ``{rows, cols, data}`` mapping or a plain (flat or nested) list under ``key``."""
    if key not in d:
        raise InputError(f"{where}: missing '{key}'")
    value = d[key]
    if isinstance(value, dict):
        for sub in ("rows", "cols", "data"):
            if sub not in value:
                raise InputError(f"{where}: '{key}' mapping needs 'rows', 'cols' and 'data', "
                                 f"missing '{sub}'")
        rows, cols, data = value["rows"], value["cols"], value["data"]
        if not (isinstance(rows, int) and isinstance(cols, int)) or rows < 1 or cols < 1:
            raise InputError(f"{where}: '{key}' rows and cols must be positive integers, got "
                             f"{rows!r}, {cols!r}")
        if not isinstance(data, (list, tuple)) or len(data) != rows * cols:
            n = len(data) if isinstance(data, (list, tuple)) else type(data).__name__
            raise InputError(f"{where}: '{key}' data must be a list of rows*cols = "
                             f"{rows * cols} numbers, got {n}")
        flat = np.array([_number(v, where, key) for v in data]).reshape(rows, cols)
    elif isinstance(value, (list, tuple)):
        items = [v for row in value for v in row] if value and all(
            isinstance(r, (list, tuple)) for r in value) else list(value)
        flat = np.array([_number(v, where, key) for v in items])
        if shape is not None:
            if flat.size != shape[0] * shape[1]:
                raise InputError(f"{where}: '{key}' must have {shape[0] * shape[1]} numbers, "
                                 f"got {flat.size}")
            flat = flat.reshape(shape)
        else:
            flat = flat.reshape(1, -1)
    else:
        raise InputError(f"{where}: '{key}' must be a {{rows, cols, data}} mapping or a list, "
                         f"got {type(value).__name__}")
    if shape is not None and flat.shape != shape:
        raise InputError(f"{where}: '{key}' must be {shape[0]}x{shape[1]}, got "
                         f"{flat.shape[0]}x{flat.shape[1]}")
    return flat


def _positive_int(d: dict, key: str, where: str) -> int:
    if key not in d:
        raise InputError(f"{where}: missing '{key}'")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
        raise InputError(f"{where}: '{key}' must be a positive integer (pixels), got {v!r}")
    return v


def intrinsics_from_dict(d, where: str) -> Intrinsics:
    """Validate a ROS ``camera_info`` mapping (docs/design.md) into :class:`Intrinsics`.

    ``camera_matrix`` and ``distortion_coefficients`` may each be a ``{rows, cols, data}``
    mapping or a plain list. ``distortion_model`` may be omitted, ``plumb_bob`` (4 or 5
    coefficients) or ``rational_polynomial`` (8). ``where`` names the source in messages.
    Raises :class:`InputError` naming ``where`` and the key.
    """
    if not isinstance(d, dict):
        raise InputError(f"{where}: expected a camera_info mapping, got {type(d).__name__}")
    width = _positive_int(d, "image_width", where)
    height = _positive_int(d, "image_height", where)
    K = _matrix(d, "camera_matrix", where, (3, 3))
    if not np.allclose(K[2], [0.0, 0.0, 1.0]) or abs(K[1, 0]) > 0:
        raise InputError(f"{where}: 'camera_matrix' must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]"
                         f", got last rows {K[1].tolist()}, {K[2].tolist()}")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(f"{where}: 'camera_matrix' focal lengths must be positive, got "
                         f"fx={K[0, 0]}, fy={K[1, 1]}")
    dist = _matrix(d, "distortion_coefficients", where, None).reshape(-1)
    model = d.get("distortion_model", "plumb_bob" if dist.size <= 5 else "rational_polynomial")
    allowed = {"plumb_bob": (0, 4, 5), "rational_polynomial": (8,)}
    if model not in allowed:
        raise InputError(f"{where}: 'distortion_model' must be plumb_bob or "
                         f"rational_polynomial, got {model!r}")
    if dist.size not in allowed[model]:
        raise InputError(f"{where}: 'distortion_coefficients' for {model} must have "
                         f"{' or '.join(str(n) for n in allowed[model])} numbers, got {dist.size}")
    rms = d.get("rms_px")
    std = d.get("std")
    if rms is not None:
        rms = _number(rms, where, "rms_px")
    if std is not None:
        if not isinstance(std, dict):
            raise InputError(f"{where}: 'std' must be a mapping name -> number, got {std!r}")
        std = {str(k): _number(v, where, f"std.{k}") for k, v in std.items()}
    try:
        return Intrinsics(width, height, K, dist if dist.size else np.zeros(5), rms_px=rms,
                          std=std)
    except InputError as err:
        raise InputError(f"{where}: {err}") from err
