"""A quick look for the commonest board-file mistake: squares counted instead of inner corners.

A 10 x 7 square checkerboard has 9 x 6 inner corners. Given ``inner_corners: [10, 7]`` the full
detector tries every variant on every frame before saying "not found" (minutes for a session);
OpenCV's classic detector on a half-size copy answers the same question for one frame in a few
milliseconds, its sector-based detector (tried when that fails) in a tenth of a second.
:func:`probe_size` asks it for the declared size and, when that fails, for one fewer (and one
more) in each direction; :func:`off_by_one_size` judges a few frames; :func:`check_board_size`
turns a mismatch into the one-line error.

Pure: images (arrays) in, a size or an error out. Reading the images is the caller's (the store's
importer, the detection workflow): it hands in ``(name, image)`` pairs, lazily when it likes, and
leaves out the frames it cannot read.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from armcal.core.errors import InputError
from armcal.solver.board import BoardSpec
from armcal.solver.detection.checkerboard import find_classic


def _grey(image: np.ndarray) -> np.ndarray:
    grey = image if image.ndim == 2 else cv2.cvtColor(image[..., :3], cv2.COLOR_BGR2GRAY)
    return grey if grey.dtype == np.uint8 else cv2.convertScaleAbs(grey)


def _found(grey: np.ndarray, size: tuple[int, int]) -> bool:
    try:
        if find_classic(grey, size) is not None:  # ~2 ms on 1280x720 for a clear view
            return True
        ok, _ = cv2.findChessboardCornersSB(grey, size)  # ~70 ms
    except cv2.error:
        return False
    return bool(ok)


def probe_size(image: np.ndarray, board: BoardSpec) -> tuple[int, int] | None:
    """The inner-corner count the fast detector finds in ``image``: the board's own when found,
    else one fewer (or one more) in each direction when that is found, else None. Only for
    checkerboards (None otherwise)."""
    if board.type != "checkerboard":
        return None
    grey = _grey(image)
    cols, rows = board.inner_corners
    for size in ((cols, rows), (cols - 1, rows - 1), (cols + 1, rows + 1)):
        if min(size) >= 2 and _found(grey, size):
            return size
    return None


@dataclass(frozen=True)
class SizeMismatch:
    """A checkerboard seen one off the declared inner corners: the size seen and where."""

    size: tuple[int, int]
    frames: tuple[str, ...]


def off_by_one_size(images: Iterable[tuple[str, np.ndarray]], board: BoardSpec,
                    limit: int = 3) -> SizeMismatch | None:
    """The size the first ``limit`` of ``images`` ((name, array) pairs) show instead of the
    declared inner corners: in at least two of them (or the only one) and the declared size in
    none; else None. Stops at the first image showing the declared size (and never takes more
    than ``limit`` images from ``images``)."""
    if board.type != "checkerboard":
        return None
    declared = tuple(board.inner_corners)
    found: dict[tuple[int, int], list[str]] = {}
    looked = 0
    for name, image in images:
        looked += 1
        size = probe_size(image, board)
        if size == declared:
            return None
        if size is not None:
            found.setdefault(size, []).append(name)
        if looked >= limit:
            break
    for size, names in found.items():
        if len(names) >= min(2, looked):
            return SizeMismatch(size, tuple(names))
    return None


def check_board_size(images: Iterable[tuple[str, np.ndarray]], board: BoardSpec, where: str,
                     fix: str, limit: int = 3) -> None:
    """InputError (:func:`board_size_error`) when :func:`off_by_one_size` finds a mismatch."""
    mismatch = off_by_one_size(images, board, limit)
    if mismatch is not None:
        raise board_size_error(where, ", ".join(mismatch.frames), board, mismatch.size, fix)


def board_size_error(where: str, frame: str, board: BoardSpec, size: tuple[int, int],
                     fix: str) -> InputError:
    """The one line for a board whose inner corners are off by one (``fix``: where to set
    them)."""
    cols, rows = board.inner_corners
    squares = " (that is the number of squares)" if size == (cols - 1, rows - 1) else ""
    return InputError(
        f"{where}: no {cols}x{rows} checkerboard in {frame}, but a {size[0]}x{size[1]} one is "
        f"there: inner_corners counts the inner corners, one fewer than the squares in each "
        f"direction; [{cols}, {rows}] looks off by one{squares}: {fix} "
        f"inner_corners: [{size[0]}, {size[1]}]")
