"""Tag targets (docs/design.md, "Board file"): AprilTag, AprilGrid (Kalibr's) and ArUco grid
boards: their board-file keys and their geometry in the board frame. Kalibr's own target files
are read by :mod:`armcal.solver.targets_kalibr`.

Board frame of a tag target, as for every armcal board: x to the right of the printed face, y
down it, z = x cross y pointing out of the board's back (away from a camera that sees the print).
The origin is the centre of the first tag: a single tag's centre; for a grid, the top-left tag
(as printed). Grids are laid out on a pitch of ``square_size`` = tag + gap, so tag (c, r) (column
c, row r from the top left) has its centre at ``square_size * (c, r, 0)``.

Corner ids: ``4 * slot + j``, corner ``j`` of the tag in ``slot``, with j = 0, 1, 2, 3 the tag's
top-left, top-right, bottom-right and bottom-left corner in the board frame, i.e. at
``(-h, -h)``, ``(h, -h)``, ``(h, h)``, ``(-h, h)`` from its centre (``h`` half the tag size: the
black square's edge). Slots: a grid's tags row by row from the top left; an ``apriltag`` board's
tags in the order of its ``ids``. ``BoardSpec.tag_ids[slot]`` is the marker id printed there.

How each kind is printed:

- ``apriltag``: tags as OpenCV draws them (``cv2.aruco.generateImageMarker``), upright, each at its
  pose on the target; ``border_bits`` (default 1) black bits around the code.
- ``aprilgrid``: Kalibr's AprilGrid (``kalibr_create_target_pdf``): tag36h11 with a 2-bit black
  border, tag 0 at the bottom left, ids increasing to the right and then upwards, each tag printed
  a half turn from OpenCV's drawing of the same id, and a black square of the gap's size at every
  gap crossing, so that every tag corner is an X-junction (a checker corner). Kalibr's target
  frame (origin at the bottom-left corner of tag 0, y up) relates to armcal's by
  ``p_kalibr = (x + h, (rows - 1) * pitch + h - y, -z)``.
- ``aruco_grid``: OpenCV's ``cv2.aruco.GridBoard``: markers row by row from the top left, ids
  ``first_id`` on (or ``ids``), ``marker_separation`` white between them. OpenCV's board frame
  (origin at the top-left corner of the first marker) is armcal's shifted by ``(h, h, 0)``.
"""

from __future__ import annotations

import numpy as np

from armcal.core.errors import InputError
from armcal.core.rotations import matrix_from_rotvec

TAG_TYPES = ("apriltag", "aprilgrid", "aruco_grid")
#: AprilTag family -> (OpenCV dictionary, code bits per side, number of ids).
FAMILIES = {
    "tag16h5": ("DICT_APRILTAG_16h5", 4, 30),
    "tag25h9": ("DICT_APRILTAG_25h9", 5, 35),
    "tag36h10": ("DICT_APRILTAG_36h10", 6, 2320),
    "tag36h11": ("DICT_APRILTAG_36h11", 6, 587),
}
#: ArUco dictionary -> (code bits per side, number of ids).
ARUCO = {f"DICT_{n}X{n}_{k}": (n, k) for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)}
ARUCO["DICT_ARUCO_ORIGINAL"] = (5, 1024)
#: Kalibr's AprilGrid: its detector reads tag36h11 with a 2-bit black border.
KALIBR_FAMILY, KALIBR_BORDER_BITS = "tag36h11", 2


def family_of(dictionary: str) -> str:
    """The AprilTag family name of an OpenCV dictionary name (``"DICT_APRILTAG_36h11"``)."""
    return next(f for f, (d, _, _) in FAMILIES.items() if d == dictionary)


def code_bits(dictionary: str) -> int:
    """Code bits along a marker side for an OpenCV dictionary name."""
    for name, bits, _ in FAMILIES.values():
        if name == dictionary:
            return bits
    return ARUCO[dictionary][0]


def marker_turns(kind: str) -> int:
    """Quarter turns (counter-clockwise, as ``np.rot90``) from OpenCV's drawing of a marker to
    the printed one: Kalibr prints its tags a half turn from OpenCV's (checked bit by bit against
    kalibr_create_target_pdf's codes in the tests)."""
    return 2 if kind == "aprilgrid" else 0


# --- geometry -------------------------------------------------------------------------------

def tag_corners(kind: str, inner_corners: tuple[int, int], square_size: float,
                marker_size: float, tag_poses) -> np.ndarray:
    """(4 T, 3) corner positions in the board frame (metres) in corner-id order (module
    docstring). ``tag_poses``: per slot ``(x, y, z, rx, ry, rz)`` of the tag centre (apriltag
    boards with several tags); None: the grid layout (one tag: at the origin)."""
    h = 0.5 * float(marker_size)
    local = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])
    if kind == "apriltag" and tag_poses is not None:
        poses = np.asarray(tag_poses, dtype=float).reshape(-1, 6)
        R = matrix_from_rotvec(poses[:, 3:])
        pts = np.einsum("tij,cj->tci", R, local) + poses[:, None, :3]
        return pts.reshape(-1, 3)
    cols, rows = inner_corners
    if kind == "apriltag" and cols * rows > 1:
        raise InputError("apriltag board with several tags needs 'tag_poses'")
    k = np.arange(cols * rows)
    centres = np.stack([(k % cols) * square_size, (k // cols) * square_size,
                        np.zeros(k.size)], axis=1)
    return (centres[:, None, :] + local[None]).reshape(-1, 3)


def aprilgrid_ids(cols: int, rows: int) -> tuple[int, ...]:
    """Kalibr's tag id in every slot (row by row from the top left): id 0 is bottom left."""
    return tuple((rows - 1 - r) * cols + c for r in range(rows) for c in range(cols))


# --- board-file keys ------------------------------------------------------------------------

def _count(value, key: str, where: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise InputError(f"{where}: '{key}' must be an integer >= {minimum}, got {value!r}")
    return int(value)


def length(value, key: str, where: str) -> float:
    """A positive length in metres (a value above 1 is refused as probably millimetres)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: '{key}' must be a number in metres, got {value!r}")
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"{where}: '{key}' must be a positive length in metres, got {value!r}")
    if v > 1.0:
        raise InputError(f"{where}: '{key}' = {value!r} looks like millimetres; "
                         "board sizes are in metres (e.g. 0.025)")
    return v


def ratio(value, key: str, where: str) -> float:
    """A gap as a fraction of the tag size, in (0, 1]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= 1:
        raise InputError(f"{where}: '{key}' must be the gap between tags as a fraction of the "
                         f"tag size, in (0, 1] (0.3 = 30 %), got {value!r}")
    return float(value)


def _need(data: dict, keys, kind: str, where: str) -> None:
    for key in keys:
        if key not in data:
            raise InputError(f"{where}: {kind} board needs '{key}'")


def _family(data: dict, where: str, default: str | None = None) -> str:
    family = data.get("family", default)
    if family not in FAMILIES:
        raise InputError(f"{where}: 'family' must be one of {', '.join(FAMILIES)}, "
                         f"got {family!r}")
    return FAMILIES[family][0]


def _border(data: dict, where: str, default: int) -> int:
    value = data.get("border_bits", default)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 4:
        raise InputError(f"{where}: 'border_bits' must be an integer 1..4 (black bits around "
                         f"the code), got {value!r}")
    return int(value)


def _ids(value, key: str, where: str, n_ids: int, dictionary: str) -> tuple[int, ...]:
    if (not isinstance(value, (list, tuple)) or not value
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        raise InputError(f"{where}: '{key}' must be a list of marker ids, got {value!r}")
    bad = [v for v in value if not 0 <= v < n_ids]
    if bad:
        raise InputError(f"{where}: '{key}' has ids {bad} outside {dictionary}'s 0..{n_ids - 1}")
    if len(set(value)) != len(value):
        raise InputError(f"{where}: '{key}' lists an id twice: {list(value)}")
    return tuple(int(v) for v in value)


def _poses(value, n: int, where: str) -> tuple[tuple[float, ...], ...]:
    arr = None
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        pass
    if arr is None or arr.shape != (n, 6) or not np.all(np.isfinite(arr)):
        raise InputError(f"{where}: 'tag_poses' must list one [x, y, z, rx, ry, rz] (tag centre "
                         f"in metres, rotation vector in radians) per id ({n}), got {value!r}")
    if np.abs(arr[:, :3]).max() > 5.0:
        raise InputError(f"{where}: 'tag_poses' translations look like millimetres; they are "
                         "in metres")
    return tuple(tuple(float(v) for v in row) for row in arr)


def parse_tag_board(data: dict, where: str) -> dict:
    """BoardSpec fields (a dict) of an ``apriltag``, ``aprilgrid`` or ``aruco_grid`` mapping.
    Raises InputError naming the key."""
    kind = data["type"]
    if kind == "apriltag":
        _need(data, ("family", "tag_size", "ids"), kind, where)
        dictionary = _family(data, where)
        tag = length(data["tag_size"], "tag_size", where)
        ids = _ids(data["ids"], "ids", where, FAMILIES[family_of(dictionary)][2], dictionary)
        poses = None
        if data.get("tag_poses") is not None or len(ids) > 1:
            if data.get("tag_poses") is None:
                raise InputError(f"{where}: an apriltag board with several ids needs "
                                 "'tag_poses' (each tag centre's pose on the target)")
            poses = _poses(data["tag_poses"], len(ids), where)
        return dict(type=kind, inner_corners=(len(ids), 1), square_size=tag, marker_size=tag,
                    dictionary=dictionary, tag_ids=ids, tag_poses=poses,
                    border_bits=_border(data, where, 1))
    if kind == "aprilgrid":
        _need(data, ("tag_cols", "tag_rows", "tag_size", "tag_spacing"), kind, where)
        cols = _count(data["tag_cols"], "tag_cols", where)
        rows = _count(data["tag_rows"], "tag_rows", where)
        if cols * rows < 2:
            raise InputError(f"{where}: an aprilgrid needs at least 2 tags (one tag: "
                             "type apriltag)")
        dictionary = _family(data, where, KALIBR_FAMILY)
        if cols * rows > FAMILIES[family_of(dictionary)][2]:
            raise InputError(f"{where}: {cols} x {rows} tags need more ids than "
                             f"{family_of(dictionary)} has")
        tag = length(data["tag_size"], "tag_size", where)
        spacing = ratio(data["tag_spacing"], "tag_spacing", where)
        return dict(type=kind, inner_corners=(cols, rows), square_size=tag * (1.0 + spacing),
                    marker_size=tag, dictionary=dictionary, tag_ids=aprilgrid_ids(cols, rows),
                    border_bits=_border(data, where, KALIBR_BORDER_BITS), spacing=spacing)
    _need(data, ("markers", "marker_size", "marker_separation", "dictionary"), kind, where)
    markers = data["markers"]
    if not isinstance(markers, (list, tuple)) or len(markers) != 2:
        raise InputError(f"{where}: 'markers' must be [columns, rows], got {markers!r}")
    cols = _count(markers[0], "markers", where)
    rows = _count(markers[1], "markers", where)
    dictionary = data["dictionary"]
    if dictionary not in ARUCO:
        raise InputError(f"{where}: unknown ArUco dictionary {dictionary!r}; expected one of "
                         f"{', '.join(ARUCO)}")
    n_ids = ARUCO[dictionary][1]
    if "ids" in data:
        ids = _ids(data["ids"], "ids", where, n_ids, dictionary)
        if len(ids) != cols * rows:
            raise InputError(f"{where}: 'ids' lists {len(ids)} ids for {cols} x {rows} markers")
    else:
        first = _count(data.get("first_id", 0), "first_id", where, minimum=0)
        ids = _ids(list(range(first, first + cols * rows)), "first_id", where, n_ids,
                   dictionary)
    marker = length(data["marker_size"], "marker_size", where)
    gap = length(data["marker_separation"], "marker_separation", where)
    return dict(type=kind, inner_corners=(cols, rows), square_size=marker + gap,
                marker_size=marker, dictionary=dictionary, tag_ids=ids,
                border_bits=_border(data, where, 1), spacing=gap)


def tag_board_dict(board) -> dict:
    """The board-file mapping of a tag target (inverse of :func:`parse_tag_board`)."""
    d: dict = {"type": board.type}
    if board.type == "apriltag":
        d["family"] = family_of(board.dictionary)
        d["tag_size"] = float(board.marker_size)
        d["ids"] = list(board.tag_ids)
        if board.tag_poses is not None:
            d["tag_poses"] = [list(p) for p in board.tag_poses]
        if board.border_bits != 1:
            d["border_bits"] = int(board.border_bits)
    elif board.type == "aprilgrid":
        d["family"] = family_of(board.dictionary)
        d["tag_cols"], d["tag_rows"] = (int(v) for v in board.inner_corners)
        d["tag_size"] = float(board.marker_size)
        d["tag_spacing"] = float(board.spacing)
        if board.border_bits != KALIBR_BORDER_BITS:
            d["border_bits"] = int(board.border_bits)
    else:
        d["markers"] = [int(v) for v in board.inner_corners]
        d["marker_size"] = float(board.marker_size)
        d["marker_separation"] = float(board.spacing)
        d["dictionary"] = board.dictionary
        cols, rows = board.inner_corners
        if tuple(board.tag_ids) == tuple(range(board.tag_ids[0], board.tag_ids[0] + cols * rows)):
            if board.tag_ids[0]:
                d["first_id"] = int(board.tag_ids[0])
        else:
            d["ids"] = list(board.tag_ids)
        if board.border_bits != 1:
            d["border_bits"] = int(board.border_bits)
    return d
