"""``armcal import``: a session from a folder of images and a file of robot poses
(docs/design.md, "Importing data from elsewhere").

Pairing is checked, never shifted: CSV rows name their image; 4x4 text and ``.mat`` poses pair with
the image files of the folder in natural order (``im_2`` before ``im_10``), and a count mismatch is
an error. Only image files are paired; other files are ignored. The session is built in a hidden
temporary folder beside the target and renamed into place at the end, so a failed import leaves
nothing behind.
"""

from __future__ import annotations

import itertools
import os
import re
import shutil
import tempfile
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armcal.capture.store.images import decode_image
from armcal.capture.store.limits import IMAGE_BYTES, check_file_size
from armcal.capture.store.pose_files import PoseEntry, read_poses
from armcal.capture.store.session import (
    CACHE_DIR,
    INCOMPLETE_MARKER,
    SessionHeader,
    SessionWriter,
    image_sha256,
)
from armcal.capture.store.verify import remember_written, resolve_inside
from armcal.core.errors import InputError
from armcal.core.frames import Setup
from armcal.core.workers import init_quiet_worker
from armcal.solver import BoardSpec, Intrinsics, check_board_size

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


def natural_key(name: str) -> list:
    """Sort key that orders embedded numbers by value: ``im_2`` < ``im_10``."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


def list_images(folder: Path) -> list[Path]:
    """Image files directly in ``folder``, in natural order (other files are ignored)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: image folder not found" if not folder.exists()
                         else f"{folder}: is a file, expected the folder of images")
    images = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    return sorted(images, key=lambda p: natural_key(p.name))


@dataclass(frozen=True)
class ImportSummary:
    """What an import stored: frame count, image size (width, height), pose file format, and
    warnings (images without a pose row, removed leftovers of interrupted imports)."""

    session_path: Path
    n_frames: int
    image_size: tuple[int, int]
    pose_format: str
    warnings: tuple[str, ...] = ()
    #: (image sha256, what ``inspect`` returned) per frame, in frame order (empty without it)
    inspections: tuple[tuple[str, dict], ...] = ()


def pair_images(images_dir: Path, poses_path: Path, entries: list[PoseEntry],
                warnings: list[str] | None = None) -> list[tuple[Path, PoseEntry]]:
    """(image path, pose) pairs, checked; InputError names the file and line on any mismatch.

    CSV image paths are resolved and must stay inside ``images_dir``; two rows naming one file
    (``a.png``, ``./a.png``) are an error. Image files no row names are listed in
    ``warnings``."""
    images_dir = Path(images_dir)
    if all(e.image is not None for e in entries):
        if not images_dir.is_dir():
            list_images(images_dir)  # the error for a missing folder
        pairs = []
        seen: dict[Path, PoseEntry] = {}
        for entry in entries:
            path = resolve_inside(images_dir, entry.image, entry.where, "image")
            if path in seen:
                raise InputError(f"{entry.where}: image {entry.image} is the file "
                                 f"{seen[path].image} already paired at {seen[path].where}")
            seen[path] = entry
            if not path.is_file():
                raise InputError(f"{entry.where}: image {entry.image} not found in {images_dir}")
            if path.suffix.lower() not in IMAGE_SUFFIXES:
                raise InputError(f"{entry.where}: {entry.image} is not an image file (expected "
                                 f"one of {', '.join(IMAGE_SUFFIXES)})")
            pairs.append((path, entry))
        if warnings is not None:
            unpaired = [p.name for p in list_images(images_dir) if p.resolve() not in seen]
            if unpaired:
                shown = ", ".join(unpaired[:5]) + (f" (and {len(unpaired) - 5} more)"
                                                   if len(unpaired) > 5 else "")
                warnings.append(f"{len(unpaired)} image file(s) in {images_dir} have no row in "
                                f"{poses_path.name} and were not imported: {shown}")
        return pairs
    images = list_images(images_dir)
    for image in images:
        resolve_inside(images_dir, image.name, str(poses_path), "image")
    if len(images) != len(entries):
        raise InputError(f"{poses_path}: {len(entries)} poses but {len(images)} image files in "
                         f"{images_dir}; poses pair with images in natural order, so the counts "
                         "must match")
    return list(zip(images, entries))


def _read_image_bytes(path: Path, where: str) -> tuple[bytes, tuple[int, int], np.ndarray]:
    """PNG bytes (lossless) of an image file, its (width, height) and its pixels."""
    check_file_size(path, IMAGE_BYTES, "image file")
    raw = path.read_bytes()
    image = decode_image(raw, where, str(path))
    if image.dtype != np.uint8:
        raise InputError(f"{where}: image {path} is {image.dtype}, expected 8-bit")
    size = (int(image.shape[1]), int(image.shape[0]))
    if path.suffix.lower() == ".png":
        return raw, size, image
    from armcal.capture.store.session import encode_png

    return encode_png(image), size, image


#: Called on a frame's decoded pixels in the worker that decoded it (must be picklable).
Inspect = Callable[[np.ndarray], dict]


def _load_frame(job: tuple) -> tuple[bytes, tuple[int, int], str, dict | None]:
    """(PNG bytes, (width, height), sha256, inspection) of one image file: the one decode."""
    path, where, inspect = job
    data, size, pixels = _read_image_bytes(path, where)
    return data, size, image_sha256(data), inspect(pixels) if inspect is not None else None


#: Frames each worker may be ahead of the process that stores them: each is its encoded PNG
#: in flight (~1 MB at 1280x720, ~20 MB at 12 megapixels); 4 was no faster on 25 frames.
AHEAD = 2


class _FrameLoader:
    """:func:`_load_frame` over ``jobs`` in order, in ``workers`` processes, at most
    ``AHEAD * workers`` frames ahead of the consumer (so a slow disk write never piles decoded
    frames up in memory). One process: in this one."""

    def __init__(self, jobs: list[tuple], workers: int):
        self.jobs, self.pool, self.pending = iter(jobs), None, deque()
        if workers > 1 and len(jobs) > 1:
            # numpy loads numpy.ma on the first np.unique or np.median of a process (~15 ms):
            # once here, where the forked workers inherit it
            import numpy.ma  # noqa: F401

            self.pool = ProcessPoolExecutor(min(workers, len(jobs)), initializer=init_quiet_worker,
                                            initargs=(os.getpid(),))
            for _ in range(AHEAD * workers):
                self._submit()

    def _submit(self) -> None:
        job = next(self.jobs, None)
        if job is not None:
            self.pending.append(self.pool.submit(_load_frame, job))

    def __iter__(self):
        if self.pool is None:
            yield from map(_load_frame, self.jobs)
            return
        while self.pending:
            out = self.pending.popleft().result()
            self._submit()
            yield out

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)


def _first_images(pairs, first: np.ndarray | None):
    """(name, image) of the pairs, each decoded when asked for (the first may be already); an
    image that cannot be read is left out (the import names it when it gets there)."""
    if first is not None:
        yield pairs[0][0].name, first
    for path, entry in pairs[0 if first is None else 1:]:
        try:
            yield path.name, _read_image_bytes(path, entry.where)[2]
        except InputError:
            continue


def _staging_pid(staging: Path) -> int | None:
    try:
        return int((staging / "session" / INCOMPLETE_MARKER).read_text().strip())
    except (OSError, ValueError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


#: A staging folder without its process marker is left alone this long (s): an import that has
#: just created it starts its workers before it writes the marker.
FRESH_STAGING_S = 60.0


def _young(staging: Path) -> bool:
    try:
        return time.time() - staging.stat().st_mtime < FRESH_STAGING_S
    except OSError:
        return False


def remove_stale_staging(out: Path, warnings: list[str]) -> None:
    """Delete what an import into ``out`` that was killed (SIGKILL, power loss) left beside it:
    hidden ``.OUT.importing-*`` folders whose process is gone."""
    for staging in out.parent.glob(f".{out.name}.importing-*"):
        pid = _staging_pid(staging)
        complete = (staging / "session" / "session.yaml").is_file() and pid is None
        if (pid is not None and _alive(pid)) or complete or (pid is None and _young(staging)):
            continue
        shutil.rmtree(staging, ignore_errors=True)
        warnings.append(f"removed {staging}, left by an import that was interrupted")


def _add_frame(writer: SessionWriter, image_path: Path, entry: PoseEntry, data: bytes,
               this_size: tuple[int, int], digest: str, seen: dict | None,
               size: tuple[int, int] | None, contents: dict, inspections: list,
               intrinsics: Intrinsics | None) -> tuple[int, int]:
    """Check a frame against the frames before it and store it; the session's image size."""
    label = entry.image or image_path.name
    if digest in contents:
        name, other = contents[digest]
        raise InputError(f"{entry.where}: image {label} has the same content as {name} "
                         f"({other.where}); one picture cannot belong to two poses")
    contents[digest] = (label, entry)
    if size is not None and this_size != size:
        raise InputError(f"{entry.where}: image {image_path.name} is {this_size[0]}x"
                         f"{this_size[1]}, the others are {size[0]}x{size[1]}")
    if intrinsics is not None and this_size != (intrinsics.width, intrinsics.height):
        raise InputError(f"{entry.where}: image {image_path.name} is {this_size[0]}x"
                         f"{this_size[1]} but the intrinsics are for "
                         f"{intrinsics.width}x{intrinsics.height}")
    writer.add_frame(data, entry.T_base_tcp, source=entry.where, image_name=image_path.name,
                     sha256=digest)
    if seen is not None:
        inspections.append((digest, seen))
    return this_size


def import_session(images_dir: Path, poses_path: Path, board: BoardSpec, out: Path, *,
                   setup: str = "eye-to-hand", intrinsics: Intrinsics | None = None,
                   progress=None, quaternion_order: str | None = None,
                   inspect: Inspect | None = None, workers: int = 1,
                   before_commit: Callable | None = None) -> ImportSummary:
    """Build a session at ``out`` from images and poses; nothing is left at ``out`` on error.

    Every image is decoded once, in ``workers`` processes; ``inspect`` (when given) is called
    on its pixels there and what it returns comes back in the summary's ``inspections`` (the
    import workflow detects the board this way, while the frame is decoded).
    ``before_commit(session, inspections)``, when given, is called on the complete session
    while it is still in its staging folder (what it writes there is renamed with it).
    ``progress``, when given, is called as ``progress(done, total)`` after each frame. The
    session is built in a hidden staging folder marked incomplete (refused by every command
    until the import finishes); leftovers of killed imports into ``out`` are removed.
    """
    setup = Setup.parse(setup, "--setup")
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"{out}: already exists and is not empty; choose a new session folder")
    poses_path = Path(poses_path)
    entries = read_poses(poses_path, quaternion_order)
    warnings: list[str] = []
    pairs = pair_images(images_dir, poses_path, entries, warnings)
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_staging(out, warnings)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.importing-", dir=out.parent))
    try:
        # with ``inspect`` every frame goes through the workers, and the board-size probe
        # (which decodes the first frames here) runs only when the first frame shows no board;
        # the workers start first, and decode while the session folder is set up
        first_here = inspect is None and bool(pairs)
        loader = _FrameLoader([(path, entry.where, inspect)
                               for path, entry in pairs[1 if first_here else 0:]], workers)
        try:
            header = SessionHeader(setup=setup, board=board, source="import", extra={
                "imported_from": {"images": str(Path(images_dir).resolve()),
                                  "poses": str(poses_path.resolve())}})
            writer = SessionWriter.create(staging / "session", header, intrinsics,
                                          incomplete=True)
            size = None
            contents: dict[str, tuple[str, PoseEntry]] = {}
            inspections: list[tuple[str, dict]] = []
            loaded = iter(loader)
            if first_here:
                data, first_size, pixels = _read_image_bytes(pairs[0][0], pairs[0][1].where)
                check_board_size(_first_images(pairs, pixels), board, "--board",
                                 "correct the board file:")
                del pixels
                loaded = itertools.chain([(data, first_size, image_sha256(data), None)], loader)
            elif pairs:
                first = next(loaded)
                if not first[3].get("found", True):
                    check_board_size(_first_images(pairs, None), board, "--board",
                                     "correct the board file:")
                loaded = itertools.chain([first], loaded)
            for k, ((image_path, entry), (data, this_size, digest, seen)) in enumerate(
                    zip(pairs, loaded, strict=True)):
                size = _add_frame(writer, image_path, entry, data, this_size, digest, seen,
                                  size, contents, inspections, intrinsics)
                if progress is not None:
                    progress(k + 1, len(pairs))
        finally:
            loader.close()
        writer.mark("close", "imported")
        if before_commit is not None:
            before_commit(writer.session, inspections)
        writer.complete()
        if out.exists():
            out.rmdir()
        (staging / "session").rename(out)
        # the frames were written from bytes hashed on the way: the first load only stats them
        remember_written(out / CACHE_DIR, [(f.image, out / f.image, f.image_sha256)
                                           for f in writer.frames])
    except OSError as exc:  # name the session being imported, not the hidden staging folder
        name = str(exc.filename or "").replace(str(staging / "session"), str(out))
        raise type(exc)(exc.errno, exc.strerror or str(exc), name or str(out)) from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return ImportSummary(out, len(pairs), size or (0, 0), poses_path.suffix.lower() or "text",
                         tuple(warnings), tuple(inspections))
