"""Board corner detection: a short cascade of OpenCV detectors with sub-pixel refinement.

Pure functions: arrays in, :class:`Detection` out; no files, no printing.

Refinement: by default every corner is moved to the saddle point of a local quadratic fit
(:func:`saddle_refine`). Measured per-axis RMS corner error on rendered 1280x720 frames (blur
0.8 px, noise 2.5 grey levels): saddle 0.011 px, cv2.cornerSubPix 0.022 px, SB's raw corners
0.024 px; calibration RMS on the real KUKA set: 0.076 / 0.151 / 0.082 px.

Pixels: (0, 0) is the centre of the top-left pixel (OpenCV). Corner ids are those of
solver/board.py: the board-frame position of ``corners_px[k]`` is
``board.corner_points()[ids[k]]``. Checkerboard order rules (including the cases where the
180-degree flip is ambiguous) are in :mod:`solver.detection.checkerboard`; ChArUco ids come from
the markers (:mod:`solver.detection.charuco`).
"""

from __future__ import annotations

import numpy as np

from armcal.core.errors import InputError
from armcal.solver.board import BoardSpec
from armcal.solver.detection.apriltag import find_tags
from armcal.solver.detection.charuco import find_charuco
from armcal.solver.detection.checkerboard import find_checkerboard
from armcal.solver.detection.image import precheck, sharpness_of, to_grey
from armcal.solver.detection.types import Detection, DetectorSettings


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

    grey = to_grey(image)
    reason = precheck(grey, settings)
    if reason:
        return Detection(False, reason=reason, sharpness=sharpness_of(grey))
    if board.type == "checkerboard":
        corners, ids, method, reason = find_checkerboard(grey, board, settings)
    elif board.type == "charuco":
        corners, ids, method, reason = find_charuco(grey, board, settings)
    elif board.is_tag_target:
        corners, ids, method, reason = find_tags(grey, board, settings)
    else:
        raise InputError(f"detect_board: board type must be 'checkerboard', 'charuco' or a "
                         f"tag target, got {board.type!r}")
    if corners is None:
        sharp = sharpness_of(grey)
        return Detection(False, reason=f"{reason} (image sharpness {sharp:.1f} grey levels^2)",
                         sharpness=sharp)
    sharp = sharpness_of(grey, corners)
    if settings.min_sharpness > 0 and sharp < settings.min_sharpness:
        return Detection(False, reason=f"board too blurred (sharpness {sharp:.1f} grey "
                         f"levels^2, need >= {settings.min_sharpness:g})", sharpness=sharp)
    return Detection(True, corners, ids, "", method, sharp)
