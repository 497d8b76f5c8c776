"""Image preparation for the detection cascade: grey conversion, sharpness, the searched variants
(gamma, CLAHE) and the cheap rejection of blank or dark images. Pure functions on arrays."""

from __future__ import annotations

import cv2
import numpy as np

from armcal.core.errors import InputError
from armcal.solver.detection.types import DetectorSettings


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
    if corners_px is None or len(corners_px) < 3:
        return float(cv2.Laplacian(grey, cv2.CV_64F).var())
    # the Laplacian is 3x3: a crop of the hull's box with a margin gives the same values inside
    h, w = grey.shape[:2]
    pts = np.round(np.asarray(corners_px, float)).astype(np.int32)
    x0, y0 = np.clip(pts.min(axis=0) - 3, 0, None)
    x1, y1 = np.minimum(pts.max(axis=0) + 4, [w, h])
    crop = grey[y0:y1, x0:x1]
    lap = cv2.Laplacian(crop, cv2.CV_16S)   # exact (|value| <= 1020), faster than float
    hull = cv2.convexHull((pts - [x0, y0]).reshape(-1, 1, 2))
    mask = np.zeros(crop.shape, np.uint8)
    cv2.fillConvexPoly(mask, hull, 1)
    if cv2.countNonZero(mask) < 2:
        return float(cv2.Laplacian(grey, cv2.CV_64F).var())
    _, sd = cv2.meanStdDev(lap, mask=mask)  # the variance over the hull, without a copy
    return float(sd[0, 0]) ** 2


class Variants:
    """The images the cascade searches, in order, named: ("", original), ("gamma0.5", ...),
    ("gamma2", ...), ("clahe", ...). Lazy: each copy is made when the search first reaches it
    (a board found in the original costs no CLAHE) and kept for a second pass."""

    def __init__(self, grey: np.ndarray, settings: DetectorSettings):
        self.grey, self.settings = grey, settings
        self.names = [""] + [f"gamma{g:g}" for g in settings.gammas] + (
            ["clahe"] if settings.use_clahe else [])
        self.done: dict[str, np.ndarray] = {"": grey}

    def _make(self, name: str) -> np.ndarray:
        s = self.settings
        if name == "clahe":
            clahe = cv2.createCLAHE(clipLimit=s.clahe_clip_limit,
                                    tileGridSize=(s.clahe_tiles, s.clahe_tiles))
            return clahe.apply(self.grey)
        g = float(name.removeprefix("gamma"))
        lut = np.clip(np.rint(255.0 * (np.arange(256) / 255.0) ** g), 0, 255).astype(np.uint8)
        return cv2.LUT(self.grey, lut)

    def __iter__(self):
        for name in self.names:
            if name not in self.done:
                self.done[name] = self._make(name)
            yield name, self.done[name]


def precheck(grey: np.ndarray, settings: DetectorSettings) -> str:
    """Reason to reject the image before searching ("" when it may hold a board), from the
    image's mean and standard deviation (OpenCV's: 0.07 ms for 1280x720)."""
    m, sd = cv2.meanStdDev(grey)
    mean, std = float(m[0, 0]), float(sd[0, 0])
    if mean < settings.min_mean_grey:
        return f"image too dark (mean {mean:.0f} grey levels, need >= {settings.min_mean_grey:g})"
    if std < settings.min_grey_std:
        return (f"image is blank (grey-level standard deviation {std:.1f}, "
                f"need >= {settings.min_grey_std:g})")
    return ""
