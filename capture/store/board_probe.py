"""A quick look for the commonest board-file mistake: squares counted instead of inner corners.

A 10 x 7 square checkerboard has 9 x 6 inner corners. Given ``inner_corners: [10, 7]`` the full
detector tries every variant on every frame before saying "not found" (minutes for a session);
OpenCV's classic detector on a half-size copy answers the same question for one frame in a few
milliseconds, its sector-based detector (tried when that fails) in a tenth of a second.
:func:`off_by_one_size` asks it for the declared size and, when that fails, for one fewer (and
one more) in each direction.
"""

from __future__ import annotations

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


def check_board_size(images, board: BoardSpec, where: str, fix: str,
                     limit: int = 3) -> None:
    """InputError when the first ``limit`` of ``images`` ((name, array) pairs, or callables
    returning one) show a checkerboard one off the declared inner corners: in at least two of
    them (or the only one) and the declared size in none. Stops at the first image showing the
    declared size. A frame that cannot be read is skipped."""
    if board.type != "checkerboard":
        return
    declared = tuple(board.inner_corners)
    found: dict[tuple[int, int], list[str]] = {}
    looked = 0
    for item in images:
        if looked >= limit:
            break
        try:
            name, image = item() if callable(item) else item
        except InputError:
            continue
        looked += 1
        size = probe_size(image, board)
        if size == declared:
            return
        if size is not None:
            found.setdefault(size, []).append(name)
    for size, names in found.items():
        if len(names) >= min(2, looked):
            raise board_size_error(where, ", ".join(names), board, size, fix)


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
