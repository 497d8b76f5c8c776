"""What a detection is, and every setting that changes one (the cache key).

Pixels: (0, 0) is the centre of the top-left pixel (OpenCV). Corner ids are those of
:mod:`armcal.solver.board`: the board-frame position of ``corners_px[k]`` is
``board.corner_points()[ids[k]]``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from armcal.core.errors import InputError

#: Bumped whenever the detection algorithm changes results, so cached detections are redone.
DETECTOR_VERSION = 6
#: Refinement choices and the suffix they add to ``Detection.method``.
REFINERS = {"saddle": "+saddle", "cornersubpix": "+subpix", "none": ""}


@dataclass(frozen=True)
class DetectorSettings:
    """Every setting that changes a detection result.

    Attributes:
        use_sb: try ``cv2.findChessboardCornersSB`` (checkerboard): first on boards of more
            than ``CLASSIC_FIRST_MAX_CORNERS`` inner corners, second on smaller ones.
        sb_accuracy: pass ``CALIB_CB_ACCURACY`` to it. Off by default: 2x (1280x720) to 5x
            (1920x1200) slower, and the saddle refinement below, which converges to the same
            point from any detector's start, is more accurate still (bench/bench_detection.py).
            SB never gets ``CALIB_CB_NORMALIZE_IMAGE``: its histogram equalisation worsens
            SB's corners (measured 0.03-0.04 -> 0.07-0.09 px RMS on rendered frames, 0.082 ->
            0.109 px calibration RMS on the KUKA set).
        use_classic: try ``cv2.findChessboardCorners`` (adaptive threshold): first on small
            boards (where it is ~15x faster than SB), second on large ones.
        gammas: retry the detectors on gamma-corrected copies ``255 * (I / 255) ** gamma``
            (gamma < 1 brightens a dark image).
        use_clahe: retry on a CLAHE-equalised copy (uneven light).
        use_fallbacks: when every variant failed, try the sector-based detector again with its
            own normalisation and with its exhaustive search (dark, wide-angle images).
        clahe_clip_limit, clahe_tiles: CLAHE parameters (tiles along each axis).
        refine: sub-pixel refinement of every corner on the ORIGINAL image: ``"saddle"``
            (default; :func:`saddle_refine`), ``"cornersubpix"`` (``cv2.cornerSubPix``) or
            ``"none"`` (the detector's own corners).
        refine_window_fraction: refinement half-window as a fraction of the corner's local
            square size in pixels (ChArUco further limits it to stay clear of the markers).
        refine_min_half_window, refine_max_half_window: bounds on that half-window, pixels.
        refine_max_iter, refine_eps: termination of the refinement (iterations, pixels). 10
            and 1e-3 px: the corners of 40 rendered frames are the same to 1e-4 px RMS as
            with 30 and 1e-4, in 60 % of the time (bench/bench_speed.py).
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
    use_fallbacks: bool = True
    clahe_clip_limit: float = 3.0
    clahe_tiles: int = 8
    refine: str = "saddle"
    refine_window_fraction: float = 0.3
    refine_min_half_window: int = 2
    refine_max_half_window: int = 15
    refine_max_iter: int = 10
    refine_eps: float = 1e-3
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
