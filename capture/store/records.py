"""The records of a session's append-only log (``records.jsonl``), and their validation.

Each line of ``records.jsonl`` is one JSON object with a ``kind`` and a ``crc`` (CRC-32 of the
line's canonical JSON without the ``crc`` key), so a torn or edited line is detected:

- ``frame``: one stored frame: ``index`` (1, 2, ...), ``id`` (``"f0001"``), ``image`` (path relative
  to the session), ``image_sha256``, ``T_base_tcp`` (4x4, metres), ``joints`` (6, rad, or null),
  ``tcp_offset`` (UR pose of the TCP on the flange, or null), ``robot_time`` / ``camera_time``
  (monotonic seconds, or null), ``wall_time`` (ISO 8601 UTC), ``plan_index`` (or null),
  ``source`` (where the pose came from, e.g. ``"poses.csv line 4"``), and for an imported frame
  ``image_name`` (the original image file's name, e.g. ``"im_3.png"``; absent in sessions
  written before it existed, and in captured ones).
- ``skip``: a planned pose that gave no frame: ``plan_index``, ``reason``, ``wall_time``.
- ``open`` / ``close``: a capture run started or ended (``reason``: completed, interrupted, ...).
"""

from __future__ import annotations

import json
import zlib
from dataclasses import dataclass

import numpy as np

from armcal.core.errors import InputError
from armcal.core.transforms import check_rigid

RECORD_KINDS = ("frame", "skip", "open", "close")


@dataclass(frozen=True)
class FrameRecord:
    """One stored frame of a session. ``T_base_tcp`` is (4, 4), metres; times monotonic s."""

    index: int
    id: str
    image: str
    image_sha256: str
    T_base_tcp: np.ndarray
    joints: np.ndarray | None = None
    tcp_offset: np.ndarray | None = None
    robot_time: float | None = None
    camera_time: float | None = None
    wall_time: str | None = None
    plan_index: int | None = None
    source: str | None = None
    image_name: str | None = None

    def to_dict(self) -> dict:
        """JSON-ready mapping (without ``kind`` and ``crc``); ``image_name`` only when set, so a
        captured frame's record is what it was before the field existed."""
        body = {
            "index": self.index, "id": self.id, "image": self.image,
            "image_sha256": self.image_sha256,
            "T_base_tcp": np.asarray(self.T_base_tcp, dtype=float).tolist(),
            "joints": None if self.joints is None else np.asarray(self.joints).tolist(),
            "tcp_offset": None if self.tcp_offset is None else np.asarray(self.tcp_offset).tolist(),
            "robot_time": self.robot_time, "camera_time": self.camera_time,
            "wall_time": self.wall_time, "plan_index": self.plan_index, "source": self.source,
        }
        if self.image_name is not None:
            body["image_name"] = self.image_name
        return body


@dataclass(frozen=True)
class SkipRecord:
    """A planned pose that produced no frame, and why."""

    plan_index: int | None
    reason: str
    wall_time: str | None = None


def frame_id_for(index: int) -> str:
    """The frame id of the ``index``-th frame (1-based): ``"f0001"``."""
    return f"f{index:04d}"


def _crc(body: dict) -> str:
    canonical = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return f"{zlib.crc32(canonical.encode('utf-8')):08x}"


def encode_record(kind: str, body: dict) -> str:
    """One ``records.jsonl`` line (no newline) for a record of ``kind`` with fields ``body``."""
    if kind not in RECORD_KINDS:
        raise ValueError(f"unknown record kind {kind!r}")
    full = {"kind": kind, **body}
    full["crc"] = _crc(full)
    return json.dumps(full, sort_keys=True, separators=(",", ":"), allow_nan=False)


def decode_record(line: str, where: str) -> dict:
    """Parse and check one line; raises InputError naming ``where`` (file and line)."""
    try:
        data = json.loads(line)
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: not valid JSON ({exc.msg} at column {exc.colno})") from None
    if not isinstance(data, dict) or data.get("kind") not in RECORD_KINDS:
        raise InputError(f"{where}: expected a record with kind one of {', '.join(RECORD_KINDS)}")
    crc = data.pop("crc", None)
    if crc != _crc(data):
        raise InputError(f"{where}: checksum mismatch (the record was altered or damaged)")
    return data


def _optional_vector(data: dict, key: str, n: int, where: str) -> np.ndarray | None:
    value = data.get(key)
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{where}: '{key}' must be {n} finite numbers, got {value!r}")
    return arr


def _optional_text(data: dict, key: str, where: str) -> str | None:
    value = data.get(key)
    if value is not None and not isinstance(value, str):
        raise InputError(f"{where}: '{key}' must be text, got {value!r}")
    return value


def frame_from_dict(data: dict, where: str) -> FrameRecord:
    """Validate a decoded ``frame`` record into a :class:`FrameRecord` (InputError on problems)."""
    for key in ("index", "id", "image", "image_sha256", "T_base_tcp"):
        if key not in data:
            raise InputError(f"{where}: frame record has no '{key}'")
    try:
        T = np.asarray(data["T_base_tcp"], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: 'T_base_tcp' is not a 4x4 matrix of numbers") from None
    T = check_rigid(T, f"{where}: T_base_tcp")
    return FrameRecord(
        index=int(data["index"]), id=str(data["id"]), image=str(data["image"]),
        image_sha256=str(data["image_sha256"]), T_base_tcp=T,
        joints=_optional_vector(data, "joints", 6, where),
        tcp_offset=_optional_vector(data, "tcp_offset", 6, where),
        robot_time=data.get("robot_time"), camera_time=data.get("camera_time"),
        wall_time=data.get("wall_time"), plan_index=data.get("plan_index"),
        source=data.get("source"), image_name=_optional_text(data, "image_name", where),
    )
