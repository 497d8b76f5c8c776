"""Checks of a session's frame files against their records, done on every load.

- Every record's image path must stay inside the session folder once resolved (no absolute
  path, no ``..``, no symbolic link out of it), and no two records may name the same file.
- Every frame's bytes must have the sha256 its record holds. Hashing is done once per file
  version: the result is kept in ``SESSION/cache/verified.json`` under the file's size, mtime,
  ctime and inode, so a later load only ``stat``s the files. Changing a file's bytes changes its
  ctime (which no user call can set back), so a changed frame is always hashed again; a cache
  that cannot be written (read-only folder) only costs the hashing again next time.

Since a frame is only loaded after its bytes matched its checksum, a detection cached under that
checksum can never be served for bytes that changed.

A writer that has just written a frame from bytes whose sha256 it computed records the file
version as verified without reading it back (:func:`remember_written`; ``armcal import``).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from armcal.capture.store.atomic import write_text_atomic
from armcal.capture.store.records import FrameRecord
from armcal.core.errors import InputError

CACHE_FILE = "verified.json"
_CHUNK = 1 << 20


def file_sha256(path: Path) -> str:
    """sha256 of a file's bytes, read in chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def resolve_inside(root: Path, relative: str, where: str, what: str) -> Path:
    """``root / relative`` resolved; InputError when ``relative`` is absolute or leaves
    ``root`` (``..``, a symbolic link out of it)."""
    if not relative or Path(relative).is_absolute() or relative.startswith(("/", "\\")):
        raise InputError(f"{where}: {what} {relative!r} must be a path relative to {root}")
    root_resolved = root.resolve()
    target = (root / relative).resolve()
    if target != root_resolved and root_resolved not in target.parents:
        raise InputError(f"{where}: {what} {relative!r} points outside {root} (to {target}); "
                         f"only files inside {root} are read")
    return target


def _stat_key(st: os.stat_result) -> list:
    return [st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino]


def _load_cache(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return {}
    return data if isinstance(data, dict) else {}


def verify_frame_files(session_path: Path, located: list[tuple[FrameRecord, Path, str]],
                       cache_dir: Path, warnings: list[str]) -> None:
    """Check every (frame, resolved image path, where) against its recorded sha256.

    Raises InputError naming the record line and frame when a file is missing, empty or
    changed; two records naming one file are an error, two frames with the same bytes a
    warning."""
    cache_path = cache_dir / CACHE_FILE
    cache = _load_cache(cache_path)
    changed = False
    by_path: dict[Path, str] = {}
    by_hash: dict[str, str] = {}
    for frame, image, where in located:
        if image in by_path:
            raise InputError(f"{where}: frame {frame.id} names the image {frame.image}, which "
                             f"frame {by_path[image]} names too (a hand-edited record?)")
        by_path[image] = frame.id
        if frame.image_sha256 in by_hash:
            warnings.append(f"frame {frame.id} has the same image bytes as frame "
                            f"{by_hash[frame.image_sha256]} (the camera repeated a frame?)")
        by_hash.setdefault(frame.image_sha256, frame.id)
        try:
            st = os.stat(image)
        except FileNotFoundError:
            raise InputError(f"{where}: image {frame.image} of frame {frame.id} is "
                             "missing") from None
        if not os.path.isfile(image):
            raise InputError(f"{where}: image {frame.image} of frame {frame.id} is not a file")
        key = [*_stat_key(st), frame.image_sha256]
        if cache.get(frame.image) == key:
            continue
        if st.st_size == 0:
            raise InputError(f"{where}: image {frame.image} of frame {frame.id} is empty "
                             "(0 bytes); the file was damaged after capture")
        actual = file_sha256(image)
        if actual != frame.image_sha256:
            raise InputError(f"{where}: image {frame.image} of frame {frame.id} does not match "
                             f"its recorded checksum (sha256 {actual[:12]}..., recorded "
                             f"{frame.image_sha256[:12]}...): the file was changed, swapped or "
                             "damaged after capture")
        cache[frame.image] = key
        changed = True
    if changed:
        _save_cache(cache_dir, cache)


def _save_cache(cache_dir: Path, cache: dict) -> None:
    """Write the verified-files cache (not fsynced: a lost entry only costs a hash); a
    read-only session keeps none and is verified again next time."""
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(cache_dir / CACHE_FILE, json.dumps(cache, sort_keys=True),
                          durable=False)
    except OSError:
        pass


def remember_written(cache_dir: Path, written: list[tuple[str, Path, str]]) -> None:
    """Record files this process has just written from bytes of known sha256 as verified:
    ``written`` is (image path relative to the session, file, sha256 of the bytes written).
    The entry holds the file's stat as now, so any later change to the file is hashed again;
    a cache that cannot be written only costs the hashing at the next load."""
    cache = _load_cache(cache_dir / CACHE_FILE)
    try:
        for relative, path, digest in written:
            cache[relative] = [*_stat_key(os.stat(path)), digest]
    except OSError:
        return                    # a file gone already: the next load hashes (and reports) it
    _save_cache(cache_dir, cache)
