"""Board detection over a session's frames: cached, parallel, with progress.

The cache lives in ``SESSION/cache/detections/``: one JSON file per (image content, board,
detector settings), written atomically. A re-solve of the same session never re-detects; changing
the board or any detector setting, or the image bytes, misses the cache. Frames are only loaded
after their bytes matched their recorded checksum (``capture.store.verify``) and each worker
checks them again before detecting, so the cache never serves a frame whose bytes changed.
A read-only session is detected without a cache (one warning).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from armcal.capture.store.atomic import write_text_atomic
from armcal.capture.store.images import decode_image, fingerprint
from armcal.capture.store.provenance import store_fingerprints
from armcal.capture.store.records import FrameRecord
from armcal.capture.store.session import Session, load_session
from armcal.capture.workflows.ui import UI
from armcal.core.errors import InputError
from armcal.core.workers import default_workers, init_quiet_worker
from armcal.solver import BoardSpec, Detection, DetectorSettings, check_board_size, detect_board

Progress = Callable[[int, int], None]


def cache_key(image_sha256: str, board: BoardSpec, settings: DetectorSettings) -> str:
    """Cache key of one detection: image content, board geometry, detector settings."""
    board_text = json.dumps(board.to_dict(), sort_keys=True)
    digest = hashlib.sha256(f"{image_sha256}|{board_text}|{settings.key()}".encode()).hexdigest()
    return digest[:32]


def _detect_file(args: tuple) -> dict:
    """Detect in one frame file, after checking its bytes against the record's sha256 (a frame
    changed since the session was loaded is an error, never detected or cached)."""
    path, expected, board, settings = args
    data = Path(path).read_bytes()
    if expected is not None and hashlib.sha256(data).hexdigest() != expected:
        raise InputError(f"{path}: the frame changed after the session was loaded (it no longer "
                         "matches its recorded checksum)")
    try:
        image = decode_image(data, path)
    except InputError as exc:
        return Detection(False, reason=str(exc)).to_dict()
    return detect_pixels(image, board, settings)


def detect_pixels(image, board: BoardSpec, settings: DetectorSettings) -> dict:
    """A cache entry for one decoded frame: its detection's dict, and (under
    ``FINGERPRINT_KEY``) the picture's fingerprint for the solve's provenance, taken while
    the frame is decoded anyway."""
    return {**detect_board(image, board, settings).to_dict(), FINGERPRINT_KEY: fingerprint(image)}


def cache_detections(session: Session, entries, settings: DetectorSettings,
                     warn: Callable[[str], None] | None = None) -> None:
    """Store ``entries`` ((image sha256, :func:`detect_pixels` dict) pairs, as ``armcal
    import`` makes them while it decodes) in the session's detection cache."""
    store = _CacheWriter(session.cache_dir / "detections", warn)
    board = session.header.board
    for digest, data in entries:
        data = dict(data)
        if FINGERPRINT_KEY in data:
            store.fingerprints[digest] = data.pop(FINGERPRINT_KEY)
        store(session.cache_dir / "detections" / f"{cache_key(digest, board, settings)}.json",
              data)
    store_fingerprints(session, store.fingerprints)


#: Frames probed for an off-by-one board size before a full detection run.
PROBE_FRAMES = 3


def probe_board_size(session: Session, frames: list[FrameRecord]) -> None:
    """InputError at once when the first frames show a checkerboard one off the declared
    inner corners (squares counted instead of corners), before minutes of full detection."""
    check_board_size(_readable_images(session, frames), session.header.board,
                     str(session.path / "session.yaml"),
                     "import the session again with a board file that says", PROBE_FRAMES)


def _readable_images(session: Session, frames: list[FrameRecord]):
    """``("frame f0001", pixels)`` of each frame, read when asked for; unreadable ones left out
    (the detection names them)."""
    for frame in frames:
        try:
            yield f"frame {frame.id}", session.read_image(frame)
        except InputError:
            continue


def detect_session(session: Session, settings: DetectorSettings | None = None, *,
                   frames: list[FrameRecord] | None = None, workers: int | None = None,
                   use_cache: bool = True, progress: Progress | None = None,
                   warn: Callable[[str], None] | None = None) -> dict[str, Detection]:
    """Detections for ``frames`` (default: all) keyed by frame id, from cache where possible.

    A cache that cannot be written (a read-only session) is reported once through ``warn``;
    the detections are still returned."""
    settings = settings or DetectorSettings()
    frames = session.frames if frames is None else frames
    board = session.header.board
    cache = session.cache_dir / "detections"
    results: dict[str, Detection] = {}
    todo: list[tuple[FrameRecord, Path]] = []
    for frame in frames:
        entry = cache / f"{cache_key(frame.image_sha256, board, settings)}.json"
        if use_cache and entry.is_file():
            try:
                results[frame.id] = Detection.from_dict(json.loads(entry.read_text()))
                continue
            except (ValueError, KeyError, TypeError, OSError):
                pass  # a damaged cache entry is simply recomputed
        todo.append((frame, entry))
    done = len(results)
    total = len(frames)
    if progress is not None:
        progress(done, total)
    if todo:
        store = _CacheWriter(cache, warn)
        jobs = [(str(session.image_path(f)), f.image_sha256, board, settings) for f, _ in todo]
        # the first frame here: when its board is found, the board file's size is right and
        # the off-by-one probe (a sector-based detection, ~0.15 s) is not needed
        first = _detect_file(jobs[0])
        if not first.get("found"):
            probe_board_size(session, [f for f, _ in todo])
        done = _collect(todo[:1], [first], results, done, total, progress, store)
        todo, jobs = todo[1:], jobs[1:]
        n_workers = min(workers or default_workers(), len(jobs))
        if not jobs:
            pass
        elif n_workers > 1:
            with ProcessPoolExecutor(max_workers=n_workers, initializer=init_quiet_worker,
                                     initargs=(os.getpid(),)) as pool:
                outputs = pool.map(_detect_file, jobs)
                done = _collect(todo, outputs, results, done, total, progress, store)
        else:
            done = _collect(todo, map(_detect_file, jobs), results, done, total, progress,
                            store)
        store_fingerprints(session, {k: v for k, v in store.fingerprints.items() if k})
    return {f.id: results[f.id] for f in frames}


class _CacheWriter:
    """Writes cache entries until the first OS error (read-only folder, full disk), which is
    reported once; detection goes on without a cache."""

    def __init__(self, folder: Path, warn: Callable[[str], None] | None):
        self.folder, self.warn, self.failed = folder, warn, False
        self.fingerprints: dict = {}

    def __call__(self, entry: Path, data: dict) -> None:
        if self.failed:
            return
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            write_text_atomic(entry, json.dumps(data), durable=False)  # a cache
        except OSError as exc:
            self.failed = True
            if self.warn is not None:
                self.warn(f"detections not cached: cannot write {exc.filename or self.folder} "
                          f"({exc.strerror or exc}); they are detected again next time")


#: The key of a worker's output that carries the frame's picture fingerprint.
FINGERPRINT_KEY = "_fingerprint"


def _collect(todo, outputs, results, done, total, progress, store) -> int:
    for (frame, entry), data in zip(todo, outputs):
        if FINGERPRINT_KEY in data:
            store.fingerprints[frame.image_sha256] = data.pop(FINGERPRINT_KEY)
        results[frame.id] = Detection.from_dict(data)
        store(entry, data)
        done += 1
        if progress is not None:
            progress(done, total)
    return done


def load_session_checked(path: Path, ui: UI) -> Session:
    """Load a session and pass its load warnings (torn records, ...) to ``ui``."""
    session = load_session(path)
    for message in session.warnings:
        ui.warn(message)
    return session


def detect_with_progress(session: Session, ui: UI, workers: int | None = None,
                         use_cache: bool = True) -> dict[str, Detection]:
    """:func:`detect_session` over every frame with a progress display on ``ui``."""
    with ui.progress("detecting", len(session.frames)) as update:
        return detect_session(session, workers=workers, use_cache=use_cache, progress=update,
                              warn=ui.warn)
