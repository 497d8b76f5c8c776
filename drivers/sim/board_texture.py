"""Board textures for the renderer: the printed face of a board as a grey image plus the affine
map from board-frame metres to texel coordinates.

Board frame (solver/board.py): origin at the first inner corner, x along a row of inner corners,
y down the columns, metres. A texture is sampled with nearest-texel lookup, so it is a piecewise-
constant function of the board position; square edges fall exactly on texel edges, so squares are
rendered exactly (no texture-resolution error at the corners).

Colour convention (both board types): the square diagonally before corner 0, i.e. the square
spanning board x in [-s, 0] and y in [-s, 0], is BLACK, as in OpenCV's board images. Square
``(a, b)`` (x in [a s, (a+1) s], y in [b s, (b+1) s]) is black when ``a + b`` is even.

Tag targets (solver/targets.py says how each is printed): one texel per code bit (more when the
gap between tags is not a whole number of bits, so that every edge still falls on a texel edge),
markers from OpenCV's dictionaries (``cv2.aruco.generateImageMarker``, turned as the target
prints them), white paper around: TAG_MARGIN_BITS bits around a single tag, the gap (at least
TAG_MARGIN_BITS bits) beyond a grid's outermost black. An ``apriltag`` target with several tags
is one plane per tag (:func:`board_planes`), each with its own paper.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from armcal.core.errors import InputError
from armcal.solver import BoardSpec, code_bits, marker_turns

#: Grey levels of the printed board before exposure / lighting (not 0 and 255, so that noise and
#: uneven light are not clipped on a correctly exposed frame).
BLACK_LEVEL = 30.0
WHITE_LEVEL = 220.0
#: White paper border around the outermost squares, in squares.
BORDER_SQUARES = 1
#: ChArUco texture resolution, texels per square (marker bits of a 6x6 marker at half a square
#: are 10 texels wide).
CHARUCO_TEXELS_PER_SQUARE = 160
#: White paper beyond a tag target's outermost black, in code bits (at least).
TAG_MARGIN_BITS = 2


@dataclass(frozen=True)
class BoardTexture:
    """A board's printed face.

    Attributes:
        image: (Ht, Wt) float32 grey levels (BLACK_LEVEL / WHITE_LEVEL).
        texels_per_metre: scale of the board frame in the texture.
        origin_texel: (2,) texel coordinate (pixel-centre convention) of the board-frame origin
            minus 0.5, i.e. ``u = origin_texel[0] + x * texels_per_metre`` rounds to the texel
            that contains board point x (same for v / y).
        extent_m: (x_min, y_min, x_max, y_max) of the printed paper in the board frame, metres.
    """

    image: np.ndarray
    texels_per_metre: float
    origin_texel: tuple[float, float]
    extent_m: tuple[float, float, float, float]


def _checker_texture(board: BoardSpec) -> BoardTexture:
    cols, rows = board.inner_corners
    s = board.square_size
    m = BORDER_SQUARES
    n_x, n_y = cols + 1 + 2 * m, rows + 1 + 2 * m  # one texel per square, border included
    i = np.arange(n_x)[None, :] - 1 - m  # square index a of texel column i
    j = np.arange(n_y)[:, None] - 1 - m
    inside = (i >= -1) & (i <= cols - 1) & (j >= -1) & (j <= rows - 1)
    black = inside & ((i + j) % 2 == 0)
    image = np.where(black, BLACK_LEVEL, WHITE_LEVEL).astype(np.float32)
    # texel k covers board x in [(k - 1 - m) s, (k - m) s); nearest lookup rounds u, so
    # u = x / s + 1 + m - 0.5.
    return BoardTexture(image, 1.0 / s, (1.0 + m - 0.5, 1.0 + m - 0.5),
                        (-(1 + m) * s, -(1 + m) * s, (cols + m) * s, (rows + m) * s))


def _charuco_texture(board: BoardSpec) -> BoardTexture:
    if board.squares is None or board.marker_size is None or board.dictionary is None:
        raise InputError("render: charuco board needs squares, marker_size and dictionary")
    sx, sy = board.squares
    s = board.square_size
    ppsq = CHARUCO_TEXELS_PER_SQUARE
    margin = BORDER_SQUARES * ppsq
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary))
    cv_board = cv2.aruco.CharucoBoard((sx, sy), s, board.marker_size, dictionary)
    raw = cv_board.generateImage((sx * ppsq + 2 * margin, sy * ppsq + 2 * margin),
                                 marginSize=margin, borderBits=1)
    image = np.where(raw > 127, WHITE_LEVEL, BLACK_LEVEL).astype(np.float32)
    # OpenCV's charuco frame has its origin at the outer corner of square (0, 0), which is texel
    # edge ``margin`` (pixel-centre coordinate margin - 0.5); armcal's origin is OpenCV's (s, s).
    origin = margin - 0.5 + ppsq
    return BoardTexture(image, ppsq / s, (origin, origin),
                        (-(1 + BORDER_SQUARES) * s, -(1 + BORDER_SQUARES) * s,
                         (sx - 1 + BORDER_SQUARES) * s, (sy - 1 + BORDER_SQUARES) * s))


def _texels_per_bit(gap_bits: float) -> int:
    """Fewest texels per code bit (<= 64) that put a gap of ``gap_bits`` bits on texel edges."""
    for n in range(1, 65):
        if abs(gap_bits * n - round(gap_bits * n)) < 1e-6:
            return n
    return 64


def _marker(board: BoardSpec, marker_id: int, texels: int) -> np.ndarray:
    """(texels, texels) bool, True where the marker (black square included) is black."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary))
    img = cv2.aruco.generateImageMarker(dictionary, int(marker_id), texels,
                                        borderBits=int(board.border_bits or 1))
    return np.rot90(img < 128, marker_turns(board.type))


def _tag_texture(board: BoardSpec, slots) -> BoardTexture:
    """Texture of the tags in ``slots`` laid out on the board's grid (origin: the first slot's
    tag centre), with Kalibr's corner squares for an aprilgrid."""
    cells = code_bits(board.dictionary) + 2 * int(board.border_bits or 1)
    bit = float(board.marker_size) / cells  # metres per code bit
    cols, rows = board.inner_corners if len(slots) > 1 else (1, 1)
    gap_bits = (board.square_size - board.marker_size) / bit
    n = _texels_per_bit(gap_bits)
    tag_t, gap_t = cells * n, int(round(gap_bits * n))
    pitch_t = tag_t + gap_t
    square_t = gap_t if board.type == "aprilgrid" else 0  # Kalibr's corner squares
    margin_t = square_t + max(gap_t, TAG_MARGIN_BITS * n)
    width, height = 2 * margin_t + cols * pitch_t - gap_t, 2 * margin_t + rows * pitch_t - gap_t
    black = np.zeros((height, width), bool)
    for k, slot in enumerate(slots):
        c, r = (k % cols, k // cols) if len(slots) > 1 else (0, 0)
        u, v = margin_t + c * pitch_t, margin_t + r * pitch_t
        black[v:v + tag_t, u:u + tag_t] = _marker(board, board.tag_ids[slot], tag_t)
    if square_t:
        for i in range(cols + 1):
            for j in range(rows + 1):
                u, v = margin_t + i * pitch_t - gap_t, margin_t + j * pitch_t - gap_t
                black[v:v + gap_t, u:u + gap_t] = True
    image = np.where(black, BLACK_LEVEL, WHITE_LEVEL).astype(np.float32)
    tpm = n / bit
    origin = margin_t + 0.5 * tag_t - 0.5  # texel-edge coordinate of the first tag centre - 0.5
    lo = -(margin_t + 0.5 * tag_t) / tpm
    return BoardTexture(image, tpm, (origin, origin),
                        (lo, lo, lo + width / tpm, lo + height / tpm))


@lru_cache(maxsize=8)
def board_texture(board: BoardSpec) -> BoardTexture:
    """The (cached) texture of ``board``; see the module docstring for the colour convention.
    An ``apriltag`` board with several tags has one per tag: :func:`board_planes`."""
    if board.type == "checkerboard":
        return _checker_texture(board)
    if board.type == "charuco":
        return _charuco_texture(board)
    if board.is_tag_target:
        if board.type == "apriltag" and board.tag_poses is not None:
            raise InputError("render: an apriltag target with tag_poses is drawn plane by "
                             "plane (board_planes)")
        return _tag_texture(board, range(len(board.tag_ids)))
    raise InputError(f"render: board type must be 'checkerboard', 'charuco' or a tag target, "
                     f"got {board.type!r}")


@lru_cache(maxsize=8)
def board_planes(board: BoardSpec) -> tuple[tuple[np.ndarray, BoardTexture], ...]:
    """The printed planes of ``board``: ``(T_board_plane (4, 4), texture)`` each; one plane at
    the board frame for every board but an ``apriltag`` target with ``tag_poses`` (one per tag,
    at the tag's pose, its texture centred on the tag)."""
    if board.type != "apriltag" or board.tag_poses is None:
        return ((np.eye(4), board_texture(board)),)
    out = []
    for slot, pose in enumerate(board.tag_poses):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(pose[3:]).as_matrix()
        T[:3, 3] = pose[:3]
        out.append((T, _tag_texture(board, [slot])))
    return tuple(out)
