"""Sub-pixel refinement of detected corners: the saddle-point fit (default) or cornerSubPix.

Measured per-axis RMS corner error on rendered 1280x720 frames (blur 0.8 px, noise 2.5 grey
levels): saddle 0.011 px, cv2.cornerSubPix 0.022 px, the sector-based detector's raw corners
0.024 px; calibration RMS on the real KUKA set: 0.076 / 0.151 / 0.082 px.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from armcal.solver.detection.types import DetectorSettings


@lru_cache(maxsize=64)
def _saddle_fit(h: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sampling offsets dx, dy ((2h+1)^2,) of a half-window ``h`` (float32, as the remap
    maps are: integers, exact) and the (M, 5) float64 matrix that turns the samples into the
    weighted quadratic fit's a, b, c, d, e (read-only, shared)."""
    r = np.arange(-h, h + 1, dtype=np.float64)
    dx, dy = (g.ravel() for g in np.meshgrid(r, r))
    w = np.exp(-(dx ** 2 + dy ** 2) / (2.0 * (0.5 * h) ** 2))
    A = np.stack([dx * dx, dx * dy, dy * dy, dx, dy, np.ones_like(dx)], axis=1)
    fit = np.linalg.solve(A.T @ (A * w[:, None]), (A * w[:, None]).T)[:5].T.copy()  # (M, 5)
    dx, dy = dx.astype(np.float32), dy.astype(np.float32)
    for x in (dx, dy, fit):
        x.setflags(write=False)
    return dx, dy, fit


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
    start = np.asarray(corners_px, dtype=np.float64).reshape(-1, 2)
    out = start.copy()
    half_window = np.asarray(half_window, dtype=int).reshape(-1)
    if start.shape[0] == 0:
        return out
    # Only the part of the image the windows can reach (a corner moves at most 1 px per step),
    # in float: the samples and their edge replication are those of the whole image, at a
    # fraction of the conversion's cost (0.23 ms for 1280x720).
    reach = int(half_window.max()) + max_iter + 2
    h_img, w_img = grey.shape[:2]
    x0, y0 = np.maximum(np.floor(start.min(axis=0)).astype(int) - reach, 0)
    x1, y1 = np.minimum(np.ceil(start.max(axis=0)).astype(int) + reach + 1, [w_img, h_img])
    img = np.asarray(grey[y0:y1, x0:x1], dtype=np.float32)
    start = start - (x0, y0)
    for h in np.unique(half_window):
        sel = np.flatnonzero(half_window == h)
        dx, dy, fit = _saddle_fit(int(h))
        c = start[sel].copy()
        active = np.ones(sel.size, bool)       # still a saddle
        moving = np.ones(sel.size, bool)       # last step above eps: iterate it again
        for _ in range(max_iter):
            k = np.flatnonzero(active & moving)
            if k.size == 0:
                break
            # the maps in float32 (remap's own type; it interpolates at 1/32 px)
            ck = c[k].astype(np.float32)
            patch = cv2.remap(img, ck[:, :1] + dx, ck[:, 1:] + dy, cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)
            a, b, cq, d, e = (patch.astype(np.float64) @ fit).T
            det = 4.0 * a * cq - b * b
            with np.errstate(divide="ignore", invalid="ignore"):
                sx, sy = (b * e - 2.0 * cq * d) / det, (b * d - 2.0 * a * e) / det
            good = (det < 0) & np.isfinite(sx) & np.isfinite(sy)
            active[k] &= good
            sx[~good], sy[~good] = 0.0, 0.0
            scale = np.minimum(1.0, 1.0 / np.maximum(np.hypot(sx, sy), 1e-12))  # at most 1 px
            c[k, 0] += sx * scale
            c[k, 1] += sy * scale
            moving[k] = (np.abs(sx) > eps) | (np.abs(sy) > eps)
        drifted = np.linalg.norm(c - start[sel], axis=1) > 0.5 * h
        c[drifted | ~active] = start[sel][drifted | ~active]
        out[sel] = c + (x0, y0)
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
