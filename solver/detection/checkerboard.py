"""Checkerboard detection cascade and consistent corner order.

Cascade (first success wins): ``findChessboardCornersSB`` then classic ``findChessboardCorners``
on the image, then both again on each gamma-corrected copy and on a CLAHE-equalised copy
(settings decide which stages run). Every accepted grid is put in the canonical order below and
refined (``settings.refine``, by default the saddle-point fit) on the ORIGINAL image.

Canonical order (so that corner k sits at ``board.corner_points()[k]``):

* Rows of ``cols`` corners (``board.inner_corners = (cols, rows)``), corner 0 first.
* Handedness: the printed side faces the camera, so board x (corner 0 -> 1) and board y
  (corner 0 -> cols) run like image x and y: their 2D cross product in image coordinates is
  positive. This removes mirrored orders.
* Colour: the square diagonally before corner 0 is black (OpenCV's board images), so every
  square (a, b) of the inner grid with a + b even is black. On an odd-by-even board (e.g. 9x6)
  this fixes the 180-degree flip.
* AMBIGUOUS: when cols and rows are both even or both odd, a 180-degree turn maps the board's
  colours onto themselves and no image can tell the two orders apart. Then corner 0 is the
  candidate corner nearest the image's top-left pixel (consistent between frames of a board
  that does not turn by more than ~90 degrees in the image, but not tied to a physical corner).
  The same rule settles the 90-degree turns of a square (cols == rows) board.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from armcal.solver.board import BoardSpec
from armcal.solver.detection.image import Variants
from armcal.solver.detection.subpixel import refine_corners
from armcal.solver.detection.types import REFINERS

if TYPE_CHECKING:
    from armcal.solver.detection.types import DetectorSettings

#: Classic detector flags: adaptive threshold handles uneven light.
CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
#: The classic detector is slow to give up (a 1280x720 noise image: 2.8 s) and OpenCV's own
#: FAST_CHECK gate costs 3.7 ms on a 1280x720 frame (more than the detection itself, 2.1 ms).
#: The same gate on a half-size copy costs 0.9 ms and passes every clear view of a board; when
#: it fails the classic stage is skipped for that image (the sector-based stages still run).
GATE_MIN_SIDE_PX = 480


#: Boards with at most this many inner corners try the classic detector first.
CLASSIC_FIRST_MAX_CORNERS = 100


def _find_sb(img: np.ndarray, size: tuple[int, int], accuracy: bool,
             extra_flags: int = 0) -> np.ndarray | None:
    flags = (cv2.CALIB_CB_ACCURACY if accuracy else 0) | extra_flags
    ok, corners = cv2.findChessboardCornersSB(img, size, flags=flags)
    return corners.reshape(-1, 2).astype(np.float64) if ok and corners is not None else None


def find_classic(img: np.ndarray, size: tuple[int, int]) -> np.ndarray | None:
    """The classic detector's corners in ``img`` (N, 2) px, or None. On a large image it looks
    at a half-size copy only (its quick gate, then the detection: 1.7 ms against 3.9 ms at
    full size on 1280x720); the corners it finds there (scaled back, ~0.5 px) are a start the
    sub-pixel refinement converges from. The full-size image is not tried: there the classic
    detector takes ~3 s to give up on a board cut by the image edge (the gate passes on the
    visible part), and a board too small for the half-size copy is the sector-based stage's."""
    if min(img.shape[:2]) < GATE_MIN_SIDE_PX:
        if not cv2.checkChessboard(img, size):
            return None
        return _classic(img, size)
    small = cv2.resize(img, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    if not cv2.checkChessboard(small, size):
        return None
    found = _classic(small, size)
    # a half-size pixel (i, j) covers full-size pixels 2i..2i+1: centre 2i + 0.5
    return 2.0 * found + 0.5 if found is not None else None


def _classic(img: np.ndarray, size: tuple[int, int]) -> np.ndarray | None:
    ok, corners = cv2.findChessboardCorners(img, size, flags=CLASSIC_FLAGS)
    return corners.reshape(-1, 2).astype(np.float64) if ok and corners is not None else None


def local_square_px(grid: np.ndarray) -> np.ndarray:
    """(rows * cols,) distance from each corner of a (rows, cols, 2) grid to its nearest grid
    neighbour, pixels (the local square size)."""
    rows, cols = grid.shape[:2]
    d = np.full((rows, cols), np.inf)
    if cols > 1:
        dx = np.linalg.norm(np.diff(grid, axis=1), axis=2)
        d[:, :-1] = np.minimum(d[:, :-1], dx)
        d[:, 1:] = np.minimum(d[:, 1:], dx)
    if rows > 1:
        dy = np.linalg.norm(np.diff(grid, axis=0), axis=2)
        d[:-1, :] = np.minimum(d[:-1, :], dy)
        d[1:, :] = np.minimum(d[1:, :], dy)
    return d.reshape(-1)


def _square_means(smooth: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """(rows - 1, cols - 1) grey levels of ``smooth`` at the centres of a (rows, cols, 2)
    grid's inner squares."""
    centres = 0.25 * (grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:])
    h, w = smooth.shape
    x = np.clip(np.rint(centres[..., 0]).astype(int), 0, w - 1)
    y = np.clip(np.rint(centres[..., 1]).astype(int), 0, h - 1)
    return smooth[y, x].astype(float)


def _parity_score(values: np.ndarray) -> float:
    """Mean of the (rows - 1, cols - 1) square values with a + b even minus those with a + b
    odd (negative when the even squares are black, as in the canonical order)."""
    b, a = np.indices(values.shape)
    even = (a + b) % 2 == 0
    return float(values[even].mean() - values[~even].mean())


#: The symmetric re-orderings of a (rows, cols, ...) grid the detectors may return; a square
#: board also has these transposed.
_FLIPS = (lambda g: g, lambda g: g[::-1, ::-1], lambda g: g[::-1, :], lambda g: g[:, ::-1])


def canonical_order(grey: np.ndarray, corners_px: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """Reorder (cols * rows, 2) detected corners (rows of ``cols``, any of the grid's symmetric
    orders) into the canonical order of the module docstring. Returns (N, 2) float64."""
    grid = np.asarray(corners_px, dtype=np.float64).reshape(rows, cols, 2)
    orders = list(_FLIPS)
    if cols == rows:
        orders += [lambda g, f=f: f(g).transpose(1, 0, *range(2, g.ndim)) for f in _FLIPS]

    def handed(g: np.ndarray) -> float:
        ux, uy = g[0, -1] - g[0, 0]
        vx, vy = g[-1, 0] - g[0, 0]
        return ux * vy - uy * vx

    right = [f for f in orders if handed(f(grid)) > 0] or orders
    d = np.sort(local_square_px(grid))        # the median (np.median's first call in a
    square = float(0.5 * (d[(d.size - 1) // 2] + d[d.size // 2]))  # process: +12 ms)
    k = max(1, int(0.3 * square)) | 1
    # smooth only the board's box (with a margin for the filter): the parity test reads the
    # square centres, all inside it; they are read once and re-ordered with the grid
    h, w = grey.shape[:2]
    x0, y0 = np.clip(np.floor(grid.reshape(-1, 2).min(axis=0)).astype(int) - k, 0, None)
    x1, y1 = np.minimum(np.ceil(grid.reshape(-1, 2).max(axis=0)).astype(int) + k + 1, [w, h])
    smooth = cv2.blur(grey[y0:y1, x0:x1], (k, k))           # the box only, in its own pixels
    values = _square_means(smooth, grid - (x0, y0))
    black_first = [f for f in right if _parity_score(f(values)) < 0] or right
    best = min((f(grid) for f in black_first), key=lambda g: float(np.hypot(*g[0, 0])))
    return best.reshape(-1, 2).copy()


def find_checkerboard(grey: np.ndarray, board: BoardSpec, settings: DetectorSettings
                      ) -> tuple[np.ndarray | None, np.ndarray, str, str]:
    """Run the cascade on a (H, W) uint8 image.

    Returns:
        (corners_px (N, 2) or None, ids (N,) int64, method, reason): corners in canonical order
        with ids 0..N-1 and the stage name when found; None, empty ids, "" and the reason
        otherwise.
    """
    cols, rows = board.inner_corners
    size = (cols, rows)
    tried = []
    stages = []
    if settings.use_sb:
        stages.append(("sb", lambda im: _find_sb(im, size, settings.sb_accuracy)))
    if settings.use_classic:
        stages.append(("classic", lambda im: find_classic(im, size)))
    # The cheaper detector first: the classic one on small boards (~10 ms on a 1280x720 frame
    # against ~150 ms), the sector-based one on large boards, where the classic one is the slow
    # one (0.3-0.7 s at 150-300 corners). The saddle refinement converges to the same corners
    # from either start (bench/bench_speed.py); a board the first misses still gets the second.
    if len(stages) == 2 and board.n_corners <= CLASSIC_FIRST_MAX_CORNERS:
        stages.reverse()
    # Last resorts, after every variant failed: the sector-based detector with its own
    # normalisation, then its exhaustive search. They find dark, wide-angle boards that the fast
    # stages miss (2 of the method's 10 example images); both cost 0.04-0.2 s on a 1280x720
    # image without a board, and the saddle refinement below makes their corners as accurate.
    fallbacks = []
    if settings.use_sb and settings.use_fallbacks:
        fallbacks = [("sb-normalize", lambda im: _find_sb(im, size, False,
                                                          cv2.CALIB_CB_NORMALIZE_IMAGE)),
                     ("sb-exhaustive", lambda im: _find_sb(im, size, False,
                                                           cv2.CALIB_CB_EXHAUSTIVE))]
    images = Variants(grey, settings)
    for group in (stages, fallbacks):
        for variant_name, img in images:
            for stage_name, finder in group:
                name = stage_name + (f"+{variant_name}" if variant_name else "")
                tried.append(name)
                corners = finder(img)
                if corners is None or corners.shape[0] != cols * rows:
                    continue
                ordered = canonical_order(grey, corners, cols, rows)
                square_px = local_square_px(ordered.reshape(rows, cols, 2))
                refined = refine_corners(grey, ordered, square_px, settings)
                method = name + REFINERS[settings.refine]
                return refined, np.arange(cols * rows, dtype=np.int64), method, ""
    if not tried:
        return None, np.zeros(0, np.int64), "", "no checkerboard detector enabled in settings"
    return (None, np.zeros(0, np.int64), "",
            f"no {cols}x{rows} checkerboard found by any of: {', '.join(tried)}")
