"""Calibration board geometry (docs/design.md, "Board file") in the board frame.

Tag targets (``apriltag``, ``aprilgrid``, ``aruco_grid``): their frame, corner ids and keys are in
:mod:`armcal.solver.targets`; Kalibr's target files (``target_type: ...``) are read too
(:mod:`armcal.solver.targets_kalibr`).

Board frame: origin at the first inner corner (the first corner of OpenCV's detection order, which
armcal makes consistent), x along a row of inner corners (columns index i), y down the columns
(rows index j), z = x cross y, pointing out of the board's back (away from a camera that sees the
printed side). Corner ``k`` sits at ``square_size * (k % cols, k // cols, 0)`` where ``cols`` is the
number of inner corners per row. For ChArUco boards ``cols = squares[0] - 1`` and the corner id is
OpenCV's ChArUco corner id.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from armcal.core.errors import InputError
from armcal.solver.targets import (
    TAG_TYPES,
    length,
    parse_tag_board,
    tag_board_dict,
    tag_corners,
)
from armcal.solver.targets_kalibr import board_dict_from_kalibr

ARUCO_DICTIONARIES = (
    "DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_4X4_1000",
    "DICT_5X5_50", "DICT_5X5_100", "DICT_5X5_250", "DICT_5X5_1000",
    "DICT_6X6_50", "DICT_6X6_100", "DICT_6X6_250", "DICT_6X6_1000",
    "DICT_7X7_50", "DICT_7X7_100", "DICT_7X7_250", "DICT_7X7_1000",
    "DICT_ARUCO_ORIGINAL",
)


@dataclass(frozen=True)
class BoardSpec:
    """A checkerboard, ChArUco board or tag target.

    Attributes:
        type: ``"checkerboard"``, ``"charuco"``, or a tag target: ``"apriltag"``,
            ``"aprilgrid"``, ``"aruco_grid"`` (:mod:`armcal.solver.targets`).
        inner_corners: (columns, rows) of inner corners. For ChArUco it is derived from
            ``squares`` as (squares[0] - 1, squares[1] - 1).
        square_size: side of one square in metres, as measured by the user.
        squares: ChArUco only: (columns, rows) of squares.
        marker_size: ChArUco only: side of an ArUco marker in metres.
        dictionary: ChArUco only: OpenCV predefined dictionary name, e.g. ``"DICT_6X6_250"``.
        square_size_tolerance: how well ``square_size`` is known, relative, one standard
            deviation (0.002 = 0.2 %); None: the solver's default for printed boards.

    Tag targets use the fields so (every length scales with ``square_size``, which the solver
    refines): ``inner_corners`` = (columns, rows) of tags ((n, 1) for n AprilTags);
    ``square_size`` = the tag pitch (tag + gap) of a grid, the tag size of an ``apriltag``
    board; ``marker_size`` = the tag size (black square's edge); ``dictionary`` = OpenCV's
    dictionary (``DICT_APRILTAG_36h11``); and

        tag_ids: marker id in each slot (targets.py); None for checkerboard / ChArUco.
        tag_poses: ``apriltag`` with several tags: per slot (x, y, z, rx, ry, rz) of the tag
            centre on the target (metres, rotation vector); None: one tag at the origin.
        border_bits: black bits around the code (Kalibr's AprilGrid: 2).
        spacing: ``aprilgrid``: the gap / tag size (Kalibr's tagSpacing); ``aruco_grid``: the
            marker separation in metres (kept as given, for the board file's round trip).
    """

    type: str
    inner_corners: tuple[int, int]
    square_size: float
    squares: tuple[int, int] | None = None
    marker_size: float | None = None
    dictionary: str | None = None
    square_size_tolerance: float | None = None
    tag_ids: tuple[int, ...] | None = None
    tag_poses: tuple[tuple[float, ...], ...] | None = None
    border_bits: int | None = None
    spacing: float | None = None

    @property
    def is_tag_target(self) -> bool:
        """An AprilTag, AprilGrid or ArUco grid (corners are tag corners, 4 per tag)."""
        return self.type in TAG_TYPES

    @property
    def n_corners(self) -> int:
        """Number of inner corners (= possible corner ids; tag targets: 4 per tag)."""
        return self.inner_corners[0] * self.inner_corners[1] * (4 if self.is_tag_target else 1)

    def corner_points(self, square_size: float | None = None) -> np.ndarray:
        """(N, 3) float64 corner positions in the board frame, metres, in corner-id order.

        ``square_size`` overrides the nominal size (the solver refines it); every position
        scales with it.
        """
        s = self.square_size if square_size is None else float(square_size)
        if self.is_tag_target:
            nominal = tag_corners(self.type, self.inner_corners, self.square_size,
                                  self.marker_size, self.tag_poses)
            return nominal * (s / self.square_size)
        cols, rows = self.inner_corners
        k = np.arange(cols * rows)
        return np.stack([(k % cols) * s, (k // cols) * s, np.zeros(k.size)], axis=1).astype(float)

    def scaled(self, square_size: float) -> BoardSpec:
        """This board printed at another scale: ``square_size`` and every other length with it
        (marker size, tag poses' positions, an ArUco grid's separation), as the solver's
        square-size parameter models a printer's scaling."""
        f = float(square_size) / self.square_size
        poses = None if self.tag_poses is None else tuple(
            tuple(v * f for v in p[:3]) + tuple(p[3:]) for p in self.tag_poses)
        spacing = self.spacing * f if self.type == "aruco_grid" and self.spacing else self.spacing
        return replace(self, square_size=float(square_size),
                       marker_size=None if self.marker_size is None else self.marker_size * f,
                       tag_poses=poses, spacing=spacing)

    def to_dict(self) -> dict:
        """The board-file mapping (docs/design.md) of this board, as plain Python types."""
        if self.is_tag_target:
            d = tag_board_dict(self)
        elif self.type == "checkerboard":
            d = {"type": self.type}
            d["inner_corners"] = list(self.inner_corners)
            d["square_size"] = float(self.square_size)
        else:
            d = {"type": self.type}
            d["squares"] = list(self.squares or ())
            d["square_size"] = float(self.square_size)
            d["marker_size"] = float(self.marker_size or 0.0)
            d["dictionary"] = self.dictionary
        if self.square_size_tolerance is not None:
            d["square_size_tolerance"] = float(self.square_size_tolerance)
        return d


def _int_pair(value, key: str, where: str) -> tuple[int, int]:
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        raise InputError(f"{where}: '{key}' must be a list of two integers [columns, rows], "
                         f"got {value!r}")
    if min(value) < 2:
        raise InputError(f"{where}: '{key}' must be at least [2, 2], got {list(value)}")
    return int(value[0]), int(value[1])


def _tolerance(value, where: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= 0.5:
        raise InputError(f"{where}: 'square_size_tolerance' must be a relative tolerance in "
                         f"(0, 0.5] (0.002 = 0.2 %), got {value!r}")
    return float(value)


def board_from_dict(data, where: str = "board") -> BoardSpec:
    """Validate a board-file mapping (docs/design.md, "Board file") into a :class:`BoardSpec`.

    ``where`` names the source (a file path) in error messages. Raises :class:`InputError`.
    """
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a mapping with 'type', got {type(data).__name__}")
    if "target_type" in data and "type" not in data:
        data = board_dict_from_kalibr(data, where)
    kind = data.get("type")
    if kind in TAG_TYPES:
        tolerance = _tolerance(data.get("square_size_tolerance"), where)
        return BoardSpec(**parse_tag_board(data, where), square_size_tolerance=tolerance)
    if kind not in ("checkerboard", "charuco"):
        raise InputError(f"{where}: 'type' must be one of checkerboard, charuco, "
                         f"{', '.join(TAG_TYPES)} (or a Kalibr target file with "
                         f"'target_type'), got {kind!r}")
    square = length(data.get("square_size"), "square_size", where)
    tolerance = _tolerance(data.get("square_size_tolerance"), where)
    if kind == "checkerboard":
        if "inner_corners" not in data:
            raise InputError(f"{where}: checkerboard needs 'inner_corners: [columns, rows]'")
        inner = _int_pair(data["inner_corners"], "inner_corners", where)
        return BoardSpec("checkerboard", inner, square, square_size_tolerance=tolerance)
    for key in ("squares", "marker_size", "dictionary"):
        if key not in data:
            raise InputError(f"{where}: charuco board needs '{key}'")
    squares = _int_pair(data["squares"], "squares", where)
    marker = length(data["marker_size"], "marker_size", where)
    if marker >= square:
        raise InputError(f"{where}: marker_size {marker} must be smaller than square_size {square}")
    dictionary = data["dictionary"]
    if dictionary not in ARUCO_DICTIONARIES:
        raise InputError(f"{where}: unknown ArUco dictionary {dictionary!r}; expected one of "
                         f"{', '.join(ARUCO_DICTIONARIES)}")
    return BoardSpec("charuco", (squares[0] - 1, squares[1] - 1), square, squares, marker,
                     dictionary, tolerance)
