"""What a solve saw, recorded in its calibration file, and the checks that a session given to
``validate`` (or ``report``) is fresh and of the same cell.

The solve records under ``inputs`` (docs/design.md, "Calibration file": extra keys):

- ``frames_seen``: per frame of the solved session, its ``image_sha256`` (file bytes),
  ``pixels_sha256`` (the decoded picture, whatever the encoding), ``dhash`` (a 64-bit difference
  hash of the picture: survives a lossy re-save) and ``tcp_pose`` (UR pose, m and rad);
- ``board``: the board file mapping the session had; ``image_size``: [width, height] px.

:func:`refuse_seen` refuses frames the solve saw, whatever session they sit in now: the same
file bytes or picture, or the same robot pose with a picture that differs only by noise or
compression. :func:`check_compatible` refuses a session of another board, image size or cell.
Both raise :class:`InputError` (exit 2) with the reason.
"""

from __future__ import annotations

import json

import numpy as np

from armcal.capture.store.atomic import write_text_atomic
from armcal.capture.store.calibration_frames import cell_of_session
from armcal.capture.store.images import dhash_distance, fingerprint
from armcal.core.errors import InputError
from armcal.core.transforms import T_from_ur_pose, ur_pose_of
from armcal.solver import BoardSpec, board_from_dict

#: The same pose: within this much in every translation (m) and rotation-vector (rad) entry.
SAME_POSE_M = 1e-5
SAME_POSE_RAD = 1e-5
#: The same picture by its difference hash: at most this many of 64 bits differ.
SAME_PICTURE_BITS = 6
#: Nominal square sizes further apart than this (relative) are different boards.
SQUARE_TOLERANCE = 0.01


#: Picture fingerprints by file checksum, in the session's cache folder (the checksums are
#: verified on load, so the same sha256 is the same picture): ``{sha256: [pixels, dhash]}``.
FINGERPRINT_CACHE = "fingerprints.json"


def cached_fingerprints(session) -> dict:
    """The session's fingerprint cache (empty when absent or unreadable)."""
    try:
        data = json.loads((session.cache_dir / FINGERPRINT_CACHE).read_text())
    except (OSError, ValueError):
        return {}
    return {k: v for k, v in data.items() if isinstance(v, list) and len(v) == 2} \
        if isinstance(data, dict) else {}


def store_fingerprints(session, new: dict) -> None:
    """Add ``new`` ({sha256: (pixels, dhash)}) to the cache; a cache that cannot be written
    (read-only session) is skipped: fingerprints are computed again next time."""
    if not new:
        return
    merged = {**cached_fingerprints(session), **{k: list(v) for k, v in new.items()}}
    try:
        session.cache_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(session.cache_dir / FINGERPRINT_CACHE, json.dumps(merged),
                          durable=False)
    except OSError:
        pass


def frame_fingerprints(session, frames=None) -> list[dict]:
    """The ``inputs.frames_seen`` entries of ``frames`` (default: all of ``session``), from the
    fingerprint cache where possible (detection fills it)."""
    out, cache, new = [], cached_fingerprints(session), {}
    for frame in session.frames if frames is None else frames:
        known = cache.get(frame.image_sha256) if frame.image_sha256 else None
        if known is None:
            known = new[frame.image_sha256] = fingerprint(session.read_image(frame))
        pixels, dhash = known
        out.append({"frame": frame.id, "image_sha256": frame.image_sha256,
                    "pixels_sha256": pixels, "dhash": dhash,
                    "tcp_pose": [round(float(v), 9) for v in ur_pose_of(frame.T_base_tcp)]})
    store_fingerprints(session, {k: v for k, v in new.items() if k})
    return out


def solve_provenance(session, frames=None) -> dict:
    """The ``inputs`` keys a solve of ``session`` adds: frames_seen, board, image_size."""
    frames = session.frames if frames is None else frames
    return {"board": session.header.board.to_dict(),
            "image_size": list(session.image_size(session.frames[0])),
            "frames_seen": frame_fingerprints(session, frames)}


def _seen(calibration) -> list[dict]:
    seen = calibration.inputs.get("frames_seen") or []
    return [s for s in seen if isinstance(s, dict)] if isinstance(seen, list) else []


def _same_pose(a: np.ndarray, pose) -> bool:
    try:
        T = T_from_ur_pose(np.asarray(pose, float))
    except (TypeError, ValueError):
        return False
    return bool(np.max(np.abs(a[:3, 3] - T[:3, 3])) <= SAME_POSE_M
                and np.max(np.abs(a[:3, :3] - T[:3, :3])) <= SAME_POSE_RAD)


def seen_frames(calibration, session, frames) -> list[tuple[str, str]]:
    """(frame id, why) for each of ``frames`` the solve of ``calibration`` saw already."""
    seen = _seen(calibration)
    if not seen:
        return []
    by_bytes = {s.get("image_sha256"): s.get("frame") for s in seen}
    by_pixels = {s.get("pixels_sha256"): s.get("frame") for s in seen}
    out = []
    for frame in frames:
        if frame.image_sha256 in by_bytes:
            out.append((frame.id, f"the image of solve frame {by_bytes[frame.image_sha256]}"))
            continue
        pixels, dhash = fingerprint(session.read_image(frame))
        if pixels in by_pixels:
            out.append((frame.id, f"the picture of solve frame {by_pixels[pixels]}"))
            continue
        for s in seen:
            if (isinstance(s.get("dhash"), str) and _same_pose(frame.T_base_tcp, s.get("tcp_pose"))
                    and dhash_distance(dhash, s["dhash"]) <= SAME_PICTURE_BITS):
                out.append((frame.id, f"the pose and view of solve frame {s.get('frame')}"))
                break
    return out


def refuse_seen(calibration, session, frames) -> None:
    """InputError when any of ``frames`` was seen by the solve of ``calibration`` (naming how
    many and which): validating on them would test the calibration on its own data."""
    hits = seen_frames(calibration, session, frames)
    if not hits:
        return
    shown = "; ".join(f"{fid} is {why}" for fid, why in hits[:3])
    more = f"; and {len(hits) - 3} more" if len(hits) > 3 else ""
    raise InputError(
        f"{session.path}: {len(hits)} of {len(frames)} frames were already seen by the solve of "
        f"{calibration.where} ({shown}{more}); validating on them would test the calibration "
        "on its own data: validate on a session of fresh poses")


def _board_text(board: BoardSpec) -> str:
    cols, rows = board.inner_corners
    return f"{board.type} {cols}x{rows}, {board.square_size * 1000:g} mm squares"


def _solved_board(calibration) -> BoardSpec | None:
    data = calibration.inputs.get("board")
    if not isinstance(data, dict):
        return None
    try:
        return board_from_dict(data, f"{calibration.where}: inputs.board")
    except InputError:
        return None


def compatibility_problems(calibration, session, image_size: tuple[int, int]) -> list[str]:
    """Why ``session`` cannot be judged by ``calibration``: another setup, board, image size
    or cell (empty when none is seen)."""
    problems = []
    if session.header.setup != calibration.setup:
        problems.append(f"the session is {session.header.setup}, the calibration "
                        f"{calibration.setup}")
    board, solved = session.header.board, _solved_board(calibration)
    if solved is not None:
        grid = (board.type, board.inner_corners, board.squares, board.dictionary)
        if grid != (solved.type, solved.inner_corners, solved.squares, solved.dictionary) or \
                abs(board.square_size / solved.square_size - 1) > SQUARE_TOLERANCE:
            problems.append(f"the session's board is a {_board_text(board)}, the calibration "
                            f"was solved with a {_board_text(solved)}")
    elif calibration.nominal_square_size_mm is not None and abs(
            board.square_size * 1000 / calibration.nominal_square_size_mm - 1) > SQUARE_TOLERANCE:
        problems.append(f"the session's board has {board.square_size * 1000:g} mm squares, the "
                        f"calibration was solved with {calibration.nominal_square_size_mm:g} mm")
    intr = calibration.hand_eye.intrinsics
    if tuple(image_size) != (intr.width, intr.height):
        problems.append(f"the session's images are {image_size[0]}x{image_size[1]} px, the "
                        f"calibration's camera {intr.width}x{intr.height} px")
    cell = cell_of_session(session.header)
    recorded = getattr(calibration, "cell", None) or {}
    for key in sorted(set(cell) & set(recorded)):
        if cell[key] != recorded[key]:
            problems.append(f"the session's {key} is {cell[key]!r}, the calibration's "
                            f"{recorded[key]!r}")
    return problems


def check_compatible(calibration, session) -> None:
    """InputError (exit 2) when ``session`` is of another setup, board, image size or cell
    than ``calibration`` (every reason in the one line)."""
    if not session.frames:
        raise InputError(f"{session.path}: the session has no frames")
    problems = compatibility_problems(calibration, session,
                                      session.image_size(session.frames[0]))
    if problems:
        raise InputError(f"{session.path} does not match {calibration.where}: "
                         + "; ".join(problems))
