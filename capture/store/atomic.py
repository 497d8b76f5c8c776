"""Crash-safe file writes.

``write_atomic`` never leaves a half-written file at ``path``: it writes a temporary file in the
same folder, flushes it to disk, renames it over ``path`` and flushes the folder entry. A crash at
any moment leaves either the old content or the new one. The new file gets the mode a plain
``open(path, "w")`` would give it: the old file's mode when it replaces one, else ``0o666`` less
the umask (never the ``0o600`` of a bare temporary file).

``append_line`` appends one line with a single ``write`` on an ``O_APPEND`` descriptor and
``fsync``s it; a crash mid-write can only tear that last line, which readers detect (no trailing
newline) and ignore with a warning.

Every OS failure (no space, read-only folder, permission) is raised as an :class:`OSError` whose
``filename`` is the file armcal meant to write, so the CLI names it in its one line.
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path


def fsync_dir(folder: Path) -> None:
    """Flush a folder's entries (renames, new files) to disk, where the OS allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def current_umask() -> int:
    """The process's umask (read from /proc where it can be, so no other thread sees it
    change)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def new_file_mode(path: Path) -> int:
    """The mode a normal write of ``path`` ends with: an existing file's, else 0o666 & ~umask."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        return 0o666 & ~current_umask()


def _named(exc: OSError, path: Path) -> OSError:
    """``exc`` with ``filename`` the target ``path`` (not a temporary name)."""
    return type(exc)(exc.errno, exc.strerror or str(exc), str(path))


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        written = os.write(fd, view)
        if written <= 0:
            raise OSError(0, "the write made no progress")
        view = view[written:]


def write_atomic(path: Path, data: bytes, durable: bool = True) -> None:
    """Replace ``path`` with ``data`` atomically (temporary file, fsync, rename, fsync folder).
    ``durable=False`` skips the two fsyncs, for caches: the file is still never seen half
    written by a reader, but a power cut may leave it empty or missing (a cache reader treats
    that as a miss and computes it again)."""
    path = Path(path)
    mode = new_file_mode(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise _named(exc, path) from None
    try:
        try:
            os.fchmod(fd, mode)
            _write_all(fd, data)
            if durable:
                os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise _named(exc, path) from None
        raise
    if durable:
        fsync_dir(path.parent)


def write_text_atomic(path: Path, text: str, durable: bool = True) -> None:
    """:func:`write_atomic` for UTF-8 text."""
    write_atomic(path, text.encode("utf-8"), durable)


def append_line(path: Path, line: str) -> None:
    """Append ``line`` plus a newline to ``path`` in one write, then fsync."""
    if "\n" in line:
        raise ValueError("append_line: the line must not contain a newline")
    data = (line + "\n").encode("utf-8")
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    except OSError as exc:
        raise _named(exc, Path(path)) from None
    try:
        written = os.write(fd, data)
        if written != len(data):
            raise OSError(0, f"short write ({written} of {len(data)} bytes)", str(path))
        os.fsync(fd)
    except OSError as exc:
        raise _named(exc, Path(path)) from None
    finally:
        os.close(fd)
