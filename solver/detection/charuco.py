"""ChArUco detection with ``cv2.aruco.CharucoDetector`` (OpenCV >= 4.7 API).

Partial views are fine: every corner carries its ChArUco id, which is the solver/board.py id
(OpenCV numbers the inner corners row by row, ``cols = squares[0] - 1`` per row, and places
corner k at ``square * (k % cols + 1, k // cols + 1)`` in its frame, whose origin is the outer
corner of the first square; armcal's origin is OpenCV's first inner corner).

The detector runs on the image, then on the gamma / CLAHE copies (settings) until one gives at
least ``settings.min_charuco_corners`` corners. Corners are then refined (``settings.refine``)
on the original image with a window that stays inside the marker-free zone around each corner
((square - marker) / 2 on each side).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import cv2
import numpy as np

from armcal.core.errors import InputError
from armcal.solver.board import BoardSpec
from armcal.solver.detection.image import Variants
from armcal.solver.detection.subpixel import refine_corners
from armcal.solver.detection.types import REFINERS

if TYPE_CHECKING:
    from armcal.solver.detection.types import DetectorSettings


def opencv_charuco_board(board: BoardSpec) -> cv2.aruco.CharucoBoard:
    """OpenCV's board object for a ChArUco :class:`BoardSpec` (non-legacy pattern)."""
    if board.squares is None or board.marker_size is None or board.dictionary is None:
        raise InputError("charuco board needs squares, marker_size and dictionary")
    if not hasattr(cv2.aruco, board.dictionary):
        raise InputError(f"charuco board: OpenCV has no ArUco dictionary {board.dictionary!r}")
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary))
    return cv2.aruco.CharucoBoard(tuple(board.squares), float(board.square_size),
                                  float(board.marker_size), dictionary)


@lru_cache(maxsize=8)
def _detector(board: BoardSpec) -> cv2.aruco.CharucoDetector:
    return cv2.aruco.CharucoDetector(opencv_charuco_board(board))


def _square_px_at(corners: np.ndarray, marker_corners: tuple, ratio: float) -> np.ndarray:
    """(N,) local square size (pixels) at each ChArUco corner: the shortest side of the nearest
    detected marker times square / marker."""
    quads = np.asarray([np.asarray(m, dtype=float).reshape(4, 2) for m in marker_corners])
    centres = quads.mean(axis=1)
    sides = np.linalg.norm(quads - np.roll(quads, 1, axis=1), axis=2).min(axis=1)
    nearest = np.argmin(np.linalg.norm(corners[:, None, :] - centres[None, :, :], axis=2), axis=1)
    return sides[nearest] * ratio


def find_charuco(grey: np.ndarray, board: BoardSpec, settings: DetectorSettings
                 ) -> tuple[np.ndarray | None, np.ndarray, str, str]:
    """Detect ChArUco corners in a (H, W) uint8 image.

    Returns:
        (corners_px (N, 2) float64 or None, ids (N,) int64 sorted, method, reason), as
        :func:`solver.detection.checkerboard.find_checkerboard`.
    """
    detector = _detector(board)
    need = settings.min_charuco_corners
    best_count, best_markers = 0, 0
    for variant_name, img in Variants(grey, settings):
        corners, ids, marker_corners, marker_ids = detector.detectBoard(img)
        n_markers = 0 if marker_ids is None else len(marker_ids)
        n = 0 if ids is None else len(ids)
        if n > best_count or (n == best_count and n_markers > best_markers):
            best_count, best_markers = n, n_markers
        if n < need:
            continue
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        corners = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
        order = np.argsort(ids)
        ids, corners = ids[order], corners[order]
        ratio = board.square_size / float(board.marker_size)
        square_px = _square_px_at(corners, marker_corners, ratio)
        # Marker-free half-width around a corner, as a fraction of the square, with a margin
        # for blur and for the window's corners reaching diagonally.
        clear = 0.8 * 0.5 * (1.0 - float(board.marker_size) / board.square_size)
        refined = refine_corners(grey, corners, square_px, settings, max_fraction=clear)
        method = ("charuco" + (f"+{variant_name}" if variant_name else "")
                  + REFINERS[settings.refine])
        return refined, ids, method, ""
    if best_markers == 0:
        return None, np.zeros(0, np.int64), "", "no ArUco markers of the board found"
    return (None, np.zeros(0, np.int64), "",
            f"only {best_count} ChArUco corners (need >= {need}; {best_markers} markers seen)")
