"""Per-frame sums and products over rows grouped by frame, as batched matrix products.

The solver's rows (corners, their x and y residuals) come sorted by frame, a few dozen to a few
hundred per frame. Per-frame quantities (each frame's normal matrix ``sum_r A_r^T B_r``, each
corner's product with its frame's rotation) are a batched product of (F, rows, ...) blocks when
every frame has the same number of rows, and otherwise after padding each frame's block with
zero rows to the longest: zeros add nothing to a sum, and padded rows are dropped again. Both
are exact and ~10x faster than per-row outer products reduced with ``np.add.reduceat`` or
numpy's broadcast over thousands of 3x3 products.
"""

from __future__ import annotations

import numpy as np


def row_slots(rows_frame: np.ndarray, n_frames: int) -> tuple[int, np.ndarray | None]:
    """(longest frame's row count, (R,) slot of every row in an (F, longest) padded block),
    for (R,) frame numbers sorted ascending; the slots are None when every frame has the
    same count (no padding needed)."""
    rows_frame = np.asarray(rows_frame, dtype=int)
    counts = np.bincount(rows_frame, minlength=n_frames)
    longest = int(counts.max()) if counts.size else 0
    if counts.size and np.all(counts == longest):
        return longest, None
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(rows_frame.size) - starts[rows_frame]
    return longest, rows_frame * longest + rank


def blocks(A: np.ndarray, n_frames: int, longest: int, slots: np.ndarray | None) -> np.ndarray:
    """(F, longest, ...) per-frame blocks of the (R, ...) rows of ``A`` (zero rows padded)."""
    if slots is None:
        return A.reshape(n_frames, longest, *A.shape[1:])
    out = np.zeros((n_frames * longest, *A.shape[1:]), dtype=A.dtype)
    out[slots] = A
    return out.reshape(n_frames, longest, *A.shape[1:])


def unblock(blocked: np.ndarray, slots: np.ndarray | None) -> np.ndarray:
    """The (R, ...) rows of (F, longest, ...) blocks (the inverse of :func:`blocks`)."""
    flat = blocked.reshape(-1, *blocked.shape[2:])
    return flat if slots is None else flat[slots]


def frame_gram(A: np.ndarray, B: np.ndarray, rows_frame: np.ndarray, n_frames: int,
               layout_slots: tuple[int, np.ndarray | None] | None = None) -> np.ndarray:
    """(F, a, b): per frame, ``sum over its rows r of outer(A[r], B[r])`` for (R, a) ``A`` and
    (R, b) ``B`` whose rows belong to frames ``rows_frame`` (sorted). ``layout_slots``: the
    :func:`row_slots` of ``rows_frame`` when known."""
    longest, slots = layout_slots or row_slots(rows_frame, n_frames)
    if longest == 0:
        return np.zeros((n_frames, A.shape[1], B.shape[1]))
    return np.swapaxes(blocks(A, n_frames, longest, slots), 1, 2) @ blocks(B, n_frames,
                                                                         longest, slots)
