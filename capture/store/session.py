"""The session store: a folder that holds everything captured, crash-safe and resumable.

Layout (documented in the README)::

    SESSION/
      session.yaml      header: format, id, setup, board, camera/robot settings, software versions
      intrinsics.yaml   optional, ROS camera_info layout (docs/design.md)
      frames/f0001.png  lossless PNG, one per frame
      records.jsonl     append-only log: one checksummed JSON record per line
                        (:mod:`capture.store.records`)
      cache/            detections keyed by image content and detector settings (re-creatable)

Writes are atomic (:mod:`capture.store.atomic`): an image is in place before the record that
names it, and a record is one fsync'd line. A crash can leave at most an orphan image (ignored)
or a torn last line (ignored with a warning, and cut off before the next append).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from armcal.capture.store.atomic import append_line, fsync_dir, write_atomic
from armcal.capture.store.images import decode_image
from armcal.capture.store.limits import RECORD_MAX_LINE, RECORDS_BYTES, check_file_size
from armcal.capture.store.records import (
    FrameRecord,
    SkipRecord,
    decode_record,
    encode_record,
    frame_from_dict,
    frame_id_for,
)
from armcal.capture.store.verify import resolve_inside, verify_frame_files
from armcal.capture.store.yaml_io import (
    load_intrinsics,
    load_yaml,
    require_mapping,
    save_intrinsics,
    save_yaml,
)
from armcal.core.errors import InputError
from armcal.core.frames import Setup
from armcal.solver import BoardSpec, Intrinsics, board_from_dict

FORMAT_NAME = "armcal-session"
FORMAT_VERSION = 1
HEADER_FILE = "session.yaml"
RECORDS_FILE = "records.jsonl"
INTRINSICS_FILE = "intrinsics.yaml"
FRAMES_DIR = "frames"
CACHE_DIR = "cache"
#: Present in a session folder while ``armcal import`` builds it (removed just before the rename).
INCOMPLETE_MARKER = ".incomplete"


def utc_now() -> str:
    """Current UTC time, ISO 8601 with milliseconds."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


def software_versions() -> dict:
    """Versions of armcal and the libraries that shape its results."""
    import platform
    import sys
    from importlib.metadata import PackageNotFoundError, version

    # scipy's version without importing it when nothing has yet (an import costs ~0.3 s)
    scipy = sys.modules.get("scipy")
    try:
        scipy_version = scipy.__version__ if scipy is not None else version("scipy")
    except PackageNotFoundError:
        scipy_version = None
    versions = {"armcal": _armcal_version(), "python": platform.python_version(),
                "numpy": np.__version__, "scipy": scipy_version, "opencv": cv2.__version__}
    try:
        versions["ur_rtde"] = version("ur_rtde")
    except PackageNotFoundError:  # optional: absent on platforms without wheels
        versions["ur_rtde"] = None
    return versions


def _armcal_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("armcal")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "unknown"


@dataclass(frozen=True)
class SessionHeader:
    """What ``session.yaml`` holds. ``camera`` / ``robot`` are the settings used, as mappings."""

    setup: Setup
    board: BoardSpec
    source: str = "capture"
    session_id: str = field(default_factory=lambda: uuid.uuid4().hex)
    created: str = field(default_factory=utc_now)
    camera: dict | None = None
    robot: dict | None = None
    software: dict = field(default_factory=software_versions)
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"format": FORMAT_NAME, "format_version": FORMAT_VERSION,
                "session_id": self.session_id, "created": self.created,
                "setup": Setup(self.setup).value,
                "source": self.source, "board": self.board.to_dict(), "camera": self.camera,
                "robot": self.robot, "software": self.software, **self.extra}


def header_from_dict(data, where: str) -> SessionHeader:
    """Validate a ``session.yaml`` mapping (InputError naming ``where`` and the key)."""
    data = require_mapping(data, where)
    if data.get("format") != FORMAT_NAME:
        raise InputError(f"{where}: not an armcal session (format is {data.get('format')!r}, "
                         f"expected {FORMAT_NAME!r})")
    if data.get("format_version") != FORMAT_VERSION:
        raise InputError(f"{where}: session format version {data.get('format_version')!r} is not "
                         f"supported (this armcal reads version {FORMAT_VERSION})")
    setup = Setup.parse(data.get("setup"), f"{where}: 'setup'")
    known = {"format", "format_version", "session_id", "created", "setup", "source", "board",
             "camera", "robot", "software"}
    return SessionHeader(
        setup=setup, board=board_from_dict(data.get("board"), f"{where}: board"),
        source=str(data.get("source", "capture")), session_id=str(data.get("session_id", "")),
        created=str(data.get("created", "")), camera=data.get("camera"), robot=data.get("robot"),
        software=data.get("software") or {},
        extra={k: v for k, v in data.items() if k not in known})


@dataclass
class Session:
    """A loaded session: header, frames in order, skipped poses, and load warnings."""

    path: Path
    header: SessionHeader
    frames: list[FrameRecord]
    skips: list[SkipRecord]
    intrinsics: Intrinsics | None
    warnings: list[str]
    closed_reason: str | None = None

    def image_path(self, frame: FrameRecord) -> Path:
        return self.path / frame.image

    def read_image(self, frame: FrameRecord) -> np.ndarray:
        """The frame's image as stored ((H, W) grey or (H, W, 3) BGR uint8); InputError when
        its bytes no longer match the record or cannot be decoded."""
        path = self.image_path(frame)
        data = path.read_bytes()
        if image_sha256(data) != frame.image_sha256:
            raise InputError(f"{path}: the image of frame {frame.id} changed after it was "
                             "checked (it no longer matches its recorded checksum)")
        return decode_image(data, str(path), f"of frame {frame.id}")

    def image_size(self, frame: FrameRecord) -> tuple[int, int]:
        """(width, height) of the frame's image from its PNG header (checked against the
        record like :meth:`read_image`, without decoding the pixels)."""
        path = self.image_path(frame)
        data = path.read_bytes()
        if image_sha256(data) != frame.image_sha256:
            raise InputError(f"{path}: the image of frame {frame.id} changed after it was "
                             "checked (it no longer matches its recorded checksum)")
        if data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR":
            return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
        image = decode_image(data, str(path), f"of frame {frame.id}")
        return int(image.shape[1]), int(image.shape[0])

    @property
    def cache_dir(self) -> Path:
        return self.path / CACHE_DIR


def _read_records(path: Path, warnings: list[str]) -> tuple[list[dict], int]:
    """Decoded records and the byte length of the intact part of ``records.jsonl``."""
    if not path.exists():
        return [], 0
    check_file_size(path, RECORDS_BYTES, "record log")
    raw = path.read_bytes()
    intact = raw.rfind(b"\n") + 1
    if intact < len(raw):
        warnings.append(f"{path}: ignored a torn last record ({len(raw) - intact} bytes without "
                        "a line end, from an interrupted write)")
    records = []
    for lineno, line in enumerate(raw[:intact].decode("utf-8", "replace").splitlines(), 1):
        if len(line) > RECORD_MAX_LINE:
            raise InputError(f"{path} line {lineno}: a record of {len(line)} characters, more "
                             f"than the {RECORD_MAX_LINE} a record can be")
        if line.strip():
            records.append((decode_record(line, f"{path} line {lineno}"), lineno))
    return records, intact


def _not_a_session(path: Path) -> InputError:
    """The error for a ``path`` without ``session.yaml``, with a hint where one is near."""
    if path.is_file():
        return InputError(f"{path}: is a file, expected a session folder (with {HEADER_FILE})")
    if not path.is_dir():
        return InputError(f"{path}: session folder not found")
    try:
        inside = sorted(p.name for p in path.iterdir() if (p / HEADER_FILE).is_file())
    except OSError:
        inside = []
    hint = ""
    if inside:
        shown = ", ".join(str(path / name) for name in inside[:3])
        hint = f"; it holds {'a session' if len(inside) == 1 else 'sessions'}: {shown}" + \
            (f" (and {len(inside) - 3} more)" if len(inside) > 3 else "")
    return InputError(f"{path / HEADER_FILE}: session header not found (not a session "
                      f"folder){hint}")


def load_session(path: Path, *, verify_images: bool = True) -> Session:
    """Load and validate a session folder; InputError names the file and bad record.

    With ``verify_images`` (the default) every frame's file must stay inside the folder and
    match its recorded sha256 (:mod:`armcal.capture.store.verify`)."""
    path = Path(path)
    if not (path / HEADER_FILE).is_file():
        raise _not_a_session(path)
    if (path / INCOMPLETE_MARKER).exists():
        raise InputError(f"{path}: an import into this folder was interrupted and never "
                         "finished; it is not a session: delete it and run armcal import again")
    header_path = path / HEADER_FILE
    header = header_from_dict(load_yaml(header_path, "session header"), str(header_path))
    intrinsics = None
    if (path / INTRINSICS_FILE).exists():
        intrinsics = load_intrinsics(path / INTRINSICS_FILE)
    warnings: list[str] = []
    records, _ = _read_records(path / RECORDS_FILE, warnings)
    frames: list[FrameRecord] = []
    located = []
    skips: list[SkipRecord] = []
    closed = None
    for data, lineno in records:
        where = f"{path / RECORDS_FILE} line {lineno}"
        kind = data["kind"]
        if kind == "frame":
            frame = frame_from_dict(data, where)
            if frame.index != len(frames) + 1:
                raise InputError(f"{where}: frame index {frame.index} out of sequence "
                                 f"(expected {len(frames) + 1})")
            image = resolve_inside(path, frame.image, where, f"image of frame {frame.id}")
            located.append((frame, image, where))
            frames.append(frame)
        elif kind == "skip":
            skips.append(SkipRecord(data.get("plan_index"), str(data.get("reason", "")),
                                    data.get("wall_time")))
        elif kind == "close":
            closed = str(data.get("reason", ""))
        elif kind == "open":
            closed = None
    if verify_images:
        verify_frame_files(path, located, path / CACHE_DIR, warnings)
    return Session(path, header, frames, skips, intrinsics, warnings, closed)


#: The first eight bytes of every PNG file.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def image_sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def encode_png(image: np.ndarray) -> bytes:
    """Lossless PNG bytes of a uint8 (H, W) or (H, W, 3) image."""
    ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:
        raise InputError("cannot encode the frame as PNG")
    return buf.tobytes()


class SessionWriter:
    """Appends frames to a session folder. Create with :meth:`create` or :meth:`resume`."""

    def __init__(self, path: Path, session: Session):
        self.path = Path(path)
        self.session = session

    @classmethod
    def create(cls, path: Path, header: SessionHeader, intrinsics: Intrinsics | None = None,
               *, incomplete: bool = False) -> SessionWriter:
        """Start a new session in ``path`` (which must not exist, or be an empty folder).

        ``incomplete``: mark the folder as not yet a session (``INCOMPLETE_MARKER``, holding
        this process's id) until :meth:`complete`; loading a marked folder is refused."""
        path = Path(path)
        if path.exists() and (not path.is_dir() or any(path.iterdir())):
            raise InputError(f"{path}: already exists and is not an empty folder; choose a new "
                             "session folder (or --resume an interrupted one)")
        (path / FRAMES_DIR).mkdir(parents=True, exist_ok=True)
        if incomplete:
            write_atomic(path / INCOMPLETE_MARKER, f"{os.getpid()}\n".encode())
        if intrinsics is not None:
            save_intrinsics(path / INTRINSICS_FILE, intrinsics)
        save_yaml(path / HEADER_FILE, header.to_dict())
        fsync_dir(path)
        reread = header_from_dict(load_yaml(path / HEADER_FILE, "session header"),
                                  str(path / HEADER_FILE))
        stored = load_intrinsics(path / INTRINSICS_FILE) if intrinsics is not None else None
        return cls(path, Session(path, reread, [], [], stored, [], None))

    def complete(self) -> None:
        """Remove the incomplete marker: from now on the folder loads as a session."""
        (self.path / INCOMPLETE_MARKER).unlink(missing_ok=True)
        fsync_dir(self.path)

    @classmethod
    def resume(cls, path: Path) -> SessionWriter:
        """Reopen a session for appending; a torn last record is cut off (kept aside)."""
        path = Path(path)
        session = load_session(path)
        records = path / RECORDS_FILE
        if records.exists():
            raw = records.read_bytes()
            intact = raw.rfind(b"\n") + 1
            if intact < len(raw):
                write_atomic(path / f"{RECORDS_FILE}.torn-{utc_now().replace(':', '')}",
                             raw[intact:])
                write_atomic(records, raw[:intact])
        (path / FRAMES_DIR).mkdir(exist_ok=True)
        return cls(path, session)

    @property
    def frames(self) -> list[FrameRecord]:
        return self.session.frames

    def _append(self, kind: str, body: dict) -> None:
        append_line(self.path / RECORDS_FILE, encode_record(kind, body))

    def add_frame(self, image: np.ndarray | bytes, T_base_tcp: np.ndarray, *,
                  joints=None, tcp_offset=None, robot_time: float | None = None,
                  camera_time: float | None = None, plan_index: int | None = None,
                  source: str | None = None, image_name: str | None = None,
                  sha256: str | None = None) -> FrameRecord:
        """Store one frame: the PNG first (atomically), then its record.

        ``image`` is a uint8 array (encoded as PNG) or the bytes of a PNG file (``sha256``: their
        digest, when the caller has it already). ``T_base_tcp`` is (4, 4), metres; ``joints``
        (6,) rad; ``tcp_offset`` (6,) UR pose; ``image_name`` the original file's name (import).
        """
        data = image if isinstance(image, bytes) else encode_png(np.asarray(image))
        index = len(self.session.frames) + 1
        frame_id = frame_id_for(index)
        rel = f"{FRAMES_DIR}/{frame_id}.png"
        write_atomic(self.path / rel, data)
        record = FrameRecord(
            index=index, id=frame_id, image=rel,
            image_sha256=sha256 if sha256 is not None and data is image else image_sha256(data),
            T_base_tcp=np.asarray(T_base_tcp, dtype=float),
            joints=None if joints is None else np.asarray(joints, dtype=float),
            tcp_offset=None if tcp_offset is None else np.asarray(tcp_offset, dtype=float),
            robot_time=robot_time, camera_time=camera_time, wall_time=utc_now(),
            plan_index=plan_index, source=source, image_name=image_name)
        self._append("frame", record.to_dict())
        self.session.frames.append(record)
        return record

    def add_skip(self, plan_index: int | None, reason: str) -> None:
        """Record that a planned pose gave no frame, and why."""
        self._append("skip", {"plan_index": plan_index, "reason": reason, "wall_time": utc_now()})
        self.session.skips.append(SkipRecord(plan_index, reason, utc_now()))

    def mark(self, kind: str, reason: str) -> None:
        """Append an ``open`` or ``close`` record (a capture run started / ended)."""
        self._append(kind, {"reason": reason, "wall_time": utc_now(), "pid": os.getpid()})
