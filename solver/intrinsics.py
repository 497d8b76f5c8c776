"""Camera intrinsics from board detections (Zhang's method, ``cv2.calibrateCamera`` run until it
converges: :mod:`armcal.solver.zhang`, with OpenCV's standard deviations), and the ROS
``camera_info`` mapping (docs/design.md, "Intrinsics file").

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
from armcal.solver.zhang import (  # noqa: F401 (the run's knobs, read here and by tests)
    CONVERGED_PX,
    CONVERGED_STD,
    MAX_ITERATIONS,
    ROUND_ITERATIONS,
    STD_NAMES,
    calibrate_until_converged,
)

#: Below these, :func:`estimate_intrinsics` adds a warning.
MIN_GOOD_FRAMES = 10
MIN_GOOD_COVERAGE = 0.5
MIN_GOOD_TILT_SPREAD_DEG = 20.0
#: Coverage grid (cells across, cells down).
COVERAGE_GRID = (10, 10)
#: Fewest corners a frame needs to enter the fit.
MIN_FRAME_CORNERS = 6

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
