"""Board corner detection: a short cascade of OpenCV detectors with sub-pixel refinement.

Pure functions: arrays in, :class:`Detection` out; no files, no printing.

Refinement: by default every corner is moved to the saddle point of a local quadratic fit
(:func:`saddle_refine`). Measured per-axis RMS corner error on rendered 1280x720 frames (blur
0.8 px, noise 2.5 grey levels): saddle 0.011 px, cv2.cornerSubPix 0.022 px, SB's raw corners
0.024 px; calibration RMS on the real KUKA set: 0.076 / 0.151 / 0.082 px.

Pixels: (0, 0) is the centre of the top-left pixel (OpenCV). Corner ids are those of
solver/board.py: the board-frame position of ``corners_px[k]`` is
``board.corner_points()[ids[k]]``. Checkerboard order rules (including the cases where the
180-degree flip is ambiguous) are in :mod:`solver.detection_checkerboard`; ChArUco ids come from
the markers (:mod:`solver.detection_charuco`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

from solver.board import BoardSpec
from solver.errors import InputError

#: Bumped whenever the detection algorithm changes results, so cached detections are redone.
DETECTOR_VERSION = 1
#: Refinement choices and the suffix they add to ``Detection.method``.
REFINERS = {"saddle": "+saddle", "cornersubpix": "+subpix", "none": ""}


@dataclass(frozen=True)
class DetectorSettings:
    """Every setting that changes a detection result.

    Attributes:
        use_sb: try ``cv2.findChessboardCornersSB`` first (checkerboard).
        sb_accuracy: pass ``CALIB_CB_ACCURACY`` to it. Off by default: 2x (1280x720) to 5x
            (1920x1200) slower, and the saddle refinement below, which converges to the same
            point from any detector's start, is more accurate still (bench/bench_detection.py).
            SB never gets ``CALIB_CB_NORMALIZE_IMAGE``: its histogram equalisation worsens
            SB's corners (measured 0.03-0.04 -> 0.07-0.09 px RMS on rendered frames, 0.082 ->
            0.109 px calibration RMS on the KUKA set).
        use_classic: try ``cv2.findChessboardCorners`` (adaptive threshold) next.
        gammas: retry the detectors on gamma-corrected copies ``255 * (I / 255) ** gamma``
            (gamma < 1 brightens a dark image).
        use_clahe: retry on a CLAHE-equalised copy (uneven light).
        clahe_clip_limit, clahe_tiles: CLAHE parameters (tiles along each axis).
        refine: sub-pixel refinement of every corner on the ORIGINAL image: ``"saddle"``
            (default; :func:`saddle_refine`), ``"cornersubpix"`` (``cv2.cornerSubPix``) or
            ``"none"`` (the detector's own corners).
        refine_window_fraction: refinement half-window as a fraction of the corner's local
            square size in pixels (ChArUco further limits it to stay clear of the markers).
        refine_min_half_window, refine_max_half_window: bounds on that half-window, pixels.
        refine_max_iter, refine_eps: termination of the refinement (iterations, pixels).
        min_charuco_corners: fewest ChArUco corners accepted as a detection.
        min_mean_grey: an image darker than this mean (grey levels) is rejected at once.
        min_grey_std: an image with less grey-level spread than this is rejected as blank.
        min_sharpness: reject a found board whose sharpness (variance of the Laplacian over
            the board region, grey levels^2) is below this; 0 disables the check.
    """

    use_sb: bool = True
    sb_accuracy: bool = False
    use_classic: bool = True
    gammas: tuple[float, ...] = (0.5, 2.0)
    use_clahe: bool = True
    clahe_clip_limit: float = 3.0
    clahe_tiles: int = 8
    refine: str = "saddle"
    refine_window_fraction: float = 0.3
    refine_min_half_window: int = 2
    refine_max_half_window: int = 15
    refine_max_iter: int = 30
    refine_eps: float = 1e-4
    min_charuco_corners: int = 6
    min_mean_grey: float = 5.0
    min_grey_std: float = 2.0
    min_sharpness: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "gammas", tuple(float(g) for g in self.gammas))
        if any(not (g > 0) for g in self.gammas):
            raise InputError(f"detector settings: gammas must be positive, got {self.gammas}")
        if self.refine not in REFINERS:
            raise InputError(f"detector settings: refine must be one of {', '.join(REFINERS)}, "
                             f"got {self.refine!r}")
        if not 0 < self.refine_window_fraction < 0.5:
            raise InputError("detector settings: refine_window_fraction must be in (0, 0.5), "
                             f"got {self.refine_window_fraction}")
        if not 1 <= self.refine_min_half_window <= self.refine_max_half_window:
            raise InputError("detector settings: need 1 <= refine_min_half_window <= "
                             f"refine_max_half_window, got {self.refine_min_half_window}, "
                             f"{self.refine_max_half_window}")
        if self.min_charuco_corners < 4:
            raise InputError("detector settings: min_charuco_corners must be >= 4, got "
                             f"{self.min_charuco_corners}")

    def key(self) -> str:
        """Stable 12-hex-digit hash of these settings and DETECTOR_VERSION (for caching)."""
        payload = json.dumps({"version": DETECTOR_VERSION, **asdict(self)}, sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()[:12]


@dataclass(frozen=True)
class Detection:
    """The corners found in one image.

    Attributes:
        found: a board was detected (and passed the settings' checks).
        corners_px: (N, 2) float64 corner pixels, (0, 0) = centre of the top-left pixel;
            (0, 2) when not found.
        ids: (N,) int64 corner ids of solver/board.py; board positions are
            ``board.corner_points()[ids]``.
        reason: "" when found, else why not, in words.
        method: cascade stage that found the board and the refinement (e.g. "sb+saddle",
            "classic+clahe+saddle", "charuco+saddle", "classic+subpix" for cornerSubPix);
            "" when not found.
        sharpness: variance of the Laplacian over the board region (the whole image when not
            found), grey levels^2.
    """

    found: bool
    corners_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    reason: str = ""
    method: str = ""
    sharpness: float = 0.0

    def __post_init__(self):
        corners = np.asarray(self.corners_px, dtype=np.float64).reshape(-1, 2)
        ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        if corners.shape[0] != ids.shape[0]:
            raise InputError(f"detection: {corners.shape[0]} corners but {ids.shape[0]} ids")
        object.__setattr__(self, "corners_px", corners)
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "found", bool(self.found))
        object.__setattr__(self, "sharpness", float(self.sharpness))

    def to_dict(self) -> dict:
        """JSON-ready mapping (plain lists, floats, ints)."""
        return {"found": self.found, "corners_px": self.corners_px.tolist(),
                "ids": self.ids.tolist(), "reason": self.reason, "method": self.method,
                "sharpness": self.sharpness}

    @staticmethod
    def from_dict(d: dict) -> Detection:
        """Inverse of :meth:`to_dict`. Raises InputError naming a missing or bad key."""
        if not isinstance(d, dict):
            raise InputError(f"detection: expected a mapping, got {type(d).__name__}")
        for key in ("found", "corners_px", "ids"):
            if key not in d:
                raise InputError(f"detection: missing key '{key}'")
        try:
            corners = np.asarray(d["corners_px"], dtype=np.float64).reshape(-1, 2)
            ids = np.asarray(d["ids"], dtype=np.int64).reshape(-1)
        except (TypeError, ValueError) as err:
            raise InputError(f"detection: 'corners_px' must be [[x, y], ...] and 'ids' a list "
                             f"of integers ({err})") from err
        return Detection(bool(d["found"]), corners, ids, str(d.get("reason", "")),
                         str(d.get("method", "")), float(d.get("sharpness", 0.0)))


def to_grey(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 grey copy of a (H, W) grey, (H, W, 3) BGR or (H, W, 4) BGRA uint8 image."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise InputError(f"detect_board: image must be uint8, got dtype {img.dtype}")
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] == 1:
        return img[:, :, 0]
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim == 3 and img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
    raise InputError(f"detect_board: image must be (H, W), (H, W, 3) or (H, W, 4), "
                     f"got shape {img.shape}")


def sharpness_of(grey: np.ndarray, corners_px: np.ndarray | None = None) -> float:
    """Variance of the Laplacian (grey levels^2) inside the convex hull of ``corners_px``
    ((N, 2) pixels), or over the whole image when None or fewer than 3 corners."""
    lap = cv2.Laplacian(grey, cv2.CV_64F)
    if corners_px is None or len(corners_px) < 3:
        return float(lap.var())
    hull = cv2.convexHull(np.round(corners_px).astype(np.int32).reshape(-1, 1, 2))
    mask = np.zeros(grey.shape, np.uint8)
    cv2.fillConvexPoly(mask, hull, 1)
    values = lap[mask.astype(bool)]
    return float(values.var()) if values.size > 1 else float(lap.var())


def variants(grey: np.ndarray, settings: DetectorSettings) -> list[tuple[str, np.ndarray]]:
    """The images the cascade searches, in order, named: ("", original), ("gamma0.5", ...),
    ("gamma2", ...), ("clahe", ...)."""
    out = [("", grey)]
    for g in settings.gammas:
        lut = np.clip(np.rint(255.0 * (np.arange(256) / 255.0) ** g), 0, 255).astype(np.uint8)
        out.append((f"gamma{g:g}", cv2.LUT(grey, lut)))
    if settings.use_clahe:
        clahe = cv2.createCLAHE(clipLimit=settings.clahe_clip_limit,
                                tileGridSize=(settings.clahe_tiles, settings.clahe_tiles))
        out.append(("clahe", clahe.apply(grey)))
    return out


def saddle_refine(grey: np.ndarray, corners_px: np.ndarray, half_window: np.ndarray,
                  max_iter: int = 30, eps: float = 1e-4) -> np.ndarray:
    """Move each corner to the saddle point of a quadratic fitted to the image around it.

    Around the current estimate c, the image (bilinear samples on a (2h+1)^2 pixel grid) is
    fitted by ``a x^2 + b x y + c y^2 + d x + e y + f`` with Gaussian weights (sigma h / 2);
    c moves to the fit's stationary point; repeat until the step is below ``eps``. A checker
    (or ChArUco) corner is point-symmetric, so at its centre the odd terms d, e vanish: the
    iteration's fixed point is the corner's symmetry centre for any corner angle, blur or
    contrast (Lucchese & Mitra's saddle-point method, iterated).

    Args:
        grey: (H, W) image.
        corners_px: (N, 2) initial corners, pixels (within ~1 px).
        half_window: (N,) int half-window h per corner, pixels.
    Returns:
        (N, 2) float64 refined corners; a corner whose fit is not a saddle, or that drifts more
        than h / 2 from its start, keeps its initial position.
    """
    img = np.asarray(grey, dtype=np.float32)
    start = np.asarray(corners_px, dtype=np.float64).reshape(-1, 2)
    out = start.copy()
    half_window = np.asarray(half_window, dtype=int).reshape(-1)
    for h in np.unique(half_window):
        sel = np.flatnonzero(half_window == h)
        r = np.arange(-h, h + 1, dtype=np.float64)
        dx, dy = (g.ravel() for g in np.meshgrid(r, r))
        w = np.exp(-(dx ** 2 + dy ** 2) / (2.0 * (0.5 * h) ** 2))
        A = np.stack([dx * dx, dx * dy, dy * dy, dx, dy, np.ones_like(dx)], axis=1)
        fit = np.linalg.solve(A.T @ (A * w[:, None]), (A * w[:, None]).T)  # (6, M)
        c = start[sel].copy()
        active = np.ones(sel.size, bool)
        for _ in range(max_iter):
            mx = (c[:, :1] + dx[None, :]).astype(np.float32)
            my = (c[:, 1:] + dy[None, :]).astype(np.float32)
            patch = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            a, b, cq, d, e = (patch.astype(np.float64) @ fit.T)[:, :5].T
            det = 4.0 * a * cq - b * b
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.stack([(b * e - 2.0 * cq * d) / det, (b * d - 2.0 * a * e) / det], 1)
            good = (det < 0) & np.all(np.isfinite(step), axis=1)
            active &= good
            step[~active] = 0.0
            norm = np.linalg.norm(step, axis=1, keepdims=True)
            c += np.where(norm > 1.0, step / np.maximum(norm, 1e-12), step)  # at most 1 px
            if not np.any(np.abs(step) > eps):
                break
        drifted = np.linalg.norm(c - start[sel], axis=1) > 0.5 * h
        c[drifted | ~active] = start[sel][drifted | ~active]
        out[sel] = c
    return out


def refine_corners(grey: np.ndarray, corners_px: np.ndarray, square_px: np.ndarray,
                   settings: DetectorSettings, max_fraction: float = 0.5) -> np.ndarray:
    """Sub-pixel refinement of detected corners on ``grey``, as ``settings.refine`` says.

    Args:
        corners_px: (N, 2) initial corners, pixels.
        square_px: (N,) local square size at each corner, pixels; the half-window is
            ``min(settings.refine_window_fraction, max_fraction) * square_px``, clamped to the
            settings' bounds, so the window holds only the two edges through the corner.
    Returns:
        (N, 2) float64 refined corners (a copy of the input for ``refine="none"``).
    """
    corners = np.asarray(corners_px, dtype=np.float64).reshape(-1, 2)
    if settings.refine == "none" or corners.shape[0] == 0:
        return corners.copy()
    frac = min(settings.refine_window_fraction, max_fraction)
    half = np.clip(np.floor(frac * np.asarray(square_px, dtype=float)),
                   settings.refine_min_half_window, settings.refine_max_half_window).astype(int)
    if settings.refine == "saddle":
        return saddle_refine(grey, corners, half, settings.refine_max_iter, settings.refine_eps)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, settings.refine_max_iter,
                settings.refine_eps)
    out = corners.copy()
    for h in np.unique(half):
        sel = half == h
        pts = corners[sel].astype(np.float32).reshape(-1, 1, 2)
        refined = cv2.cornerSubPix(grey, pts, (int(h), int(h)), (-1, -1), criteria)
        out[sel] = refined.reshape(-1, 2)
    return out


def precheck(grey: np.ndarray, settings: DetectorSettings) -> str:
    """Reason to reject the image before searching ("" when it may hold a board)."""
    mean = float(grey.mean())
    if mean < settings.min_mean_grey:
        return f"image too dark (mean {mean:.0f} grey levels, need >= {settings.min_mean_grey:g})"
    std = float(grey.std())
    if std < settings.min_grey_std:
        return (f"image is blank (grey-level standard deviation {std:.1f}, "
                f"need >= {settings.min_grey_std:g})")
    return ""


def detect_board(image: np.ndarray, board: BoardSpec,
                 settings: DetectorSettings = DetectorSettings()) -> Detection:  # noqa: B008
    """Find the corners of ``board`` in ``image``.

    Args:
        image: (H, W) uint8 grey, or (H, W, 3) BGR / (H, W, 4) BGRA uint8.
        board: the board (solver/board.py).
        settings: cascade and refinement settings.
    Returns:
        A :class:`Detection`; when ``found`` is False, ``reason`` says why in words.
    Raises:
        InputError: the image is not a uint8 image of a supported shape, or the board type is
            unknown.
    """
    # imported here: both modules import this one's helpers
    from solver.detection_charuco import find_charuco
    from solver.detection_checkerboard import find_checkerboard

    grey = to_grey(image)
    reason = precheck(grey, settings)
    if reason:
        return Detection(False, reason=reason, sharpness=sharpness_of(grey))
    if board.type == "checkerboard":
        corners, ids, method, reason = find_checkerboard(grey, board, settings)
    elif board.type == "charuco":
        corners, ids, method, reason = find_charuco(grey, board, settings)
    else:
        raise InputError(f"detect_board: board type must be 'checkerboard' or 'charuco', "
                         f"got {board.type!r}")
    if corners is None:
        sharp = sharpness_of(grey)
        return Detection(False, reason=f"{reason} (image sharpness {sharp:.1f} grey levels^2)",
                         sharpness=sharp)
    sharp = sharpness_of(grey, corners)
    if settings.min_sharpness > 0 and sharp < settings.min_sharpness:
        return Detection(False, reason=f"board too blurred (sharpness {sharp:.1f} grey "
                         f"levels^2, need >= {settings.min_sharpness:g})", sharpness=sharp)
    return Detection(True, corners, ids, "", method, sharp)
