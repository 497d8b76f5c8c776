"""Reading image files: size limits before decoding, decoder chatter folded into the error, and
the fingerprints that recognise a frame again in another session.

- :func:`decode_image` turns bytes into an array or raises one :class:`InputError` line; what
  libpng prints on stderr for a damaged file ("libpng error: IDAT: CRC error") is captured and
  becomes part of that line instead of extra lines before it.
- :func:`fingerprint` gives the sha256 of the decoded pixels (the same picture, whatever its file
  encoding) and a 64-bit difference hash of the picture (the same view after a lossy re-save).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import struct
import sys
import tempfile
from collections.abc import Iterator

import cv2
import numpy as np

from armcal.capture.store.limits import IMAGE_MAX_PIXELS
from armcal.core.errors import InputError


@contextlib.contextmanager
def captured_stderr() -> Iterator[list[str]]:
    """Collect what C libraries write to file descriptor 2 meanwhile (yields a list that holds
    the text afterwards). Without a usable descriptor 2 nothing is captured."""
    out: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        yield out
        return
    try:
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                yield out
            finally:
                os.dup2(saved, 2)
                tmp.seek(0)
                out.append(tmp.read(4096).decode("utf-8", "replace"))
    finally:
        os.close(saved)


def _chatter(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return "; ".join(lines[:3])


def header_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG or JPEG header, None when not found there."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24 and data[12:16] == b"IHDR":
        return struct.unpack(">II", data[16:24])
    if data[:2] == b"\xff\xd8":
        k = 2
        while k + 9 < len(data) and data[k] == 0xFF:
            marker = data[k + 1]
            length = struct.unpack(">H", data[k + 2:k + 4])[0]
            if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD,
                          0xCE, 0xCF):
                height, width = struct.unpack(">HH", data[k + 5:k + 9])
                return width, height
            k += 2 + length
    return None


def decode_image(data: bytes, where: str, name: str = "",
                 flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    """The image in ``data`` ((H, W) grey or (H, W, 3) BGR, as stored); InputError naming
    ``where`` (and the image ``name``) when it is empty, too large or cannot be decoded (with
    the decoder's own words)."""
    label = f"image {name}" if name else "the image"
    if not data:
        raise InputError(f"{where}: {label} is empty (0 bytes)")
    dims = header_size(data)
    if dims is not None and dims[0] * dims[1] > IMAGE_MAX_PIXELS:
        raise InputError(f"{where}: {label} claims {dims[0]}x{dims[1]} pixels, more than "
                         f"the {IMAGE_MAX_PIXELS // 1_000_000} megapixels armcal decodes")
    with captured_stderr() as said:
        try:
            image = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
        except cv2.error:
            image = None
    if image is None:
        detail = _chatter("".join(said))
        raise InputError(f"{where}: cannot decode {label}"
                         + (f" ({detail})" if detail else " (not an image file, or damaged)"))
    return image


def area_mean(grey: np.ndarray, width: int, height: int) -> np.ndarray:
    """(height, width) float64 means of a (H, W) image over a ``width`` x ``height`` grid of
    equal cells (fractional pixels weighted by their share): what ``cv2.resize`` with
    ``INTER_AREA`` computes, from the image's integral (0.4 ms for 1280x720 against 1.7 ms:
    the integral of a pixel-wise constant picture is exactly bilinear between pixel corners).
    Rounded to 1e-6 grey levels, so that cells equal in exact arithmetic compare equal."""
    H, W = grey.shape[:2]
    if W < width or H < height:   # enlarging: INTER_AREA interpolates instead
        return cv2.resize(grey.astype(np.float32), (width, height),
                          interpolation=cv2.INTER_AREA).astype(np.float64)
    # exact integer sums; 32-bit while they fit (8.4 megapixels of 8-bit grey: OpenCV's double
    # integral costs ~20 ms on its first call in a process, the 32-bit one ~1 ms)
    depth = cv2.CV_32S if H * W * 255 < 2**31 and grey.dtype == np.uint8 else cv2.CV_64F
    integral = cv2.integral(np.ascontiguousarray(grey), sdepth=depth)   # (H + 1, W + 1)

    def corners(n: int, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        at = np.linspace(0.0, size, n + 1)
        lo = np.minimum(np.floor(at).astype(int), size - 1)
        return lo, lo + 1, at - lo

    y0, y1, fy = corners(height, H)
    x0, x1, fx = corners(width, W)
    rows = integral[y0].astype(np.float64) * (1.0 - fy)[:, None] + integral[y1] * fy[:, None]
    F = rows[:, x0] * (1.0 - fx) + rows[:, x1] * fx                     # (height+1, width+1)
    sums = F[1:, 1:] - F[:-1, 1:] - F[1:, :-1] + F[:-1, :-1]
    return np.round(sums / ((W / width) * (H / height)), 6)


def fingerprint(image: np.ndarray) -> tuple[str, str]:
    """(sha256 of the pixels with their shape, 64-bit difference hash as 16 hex digits)."""
    image = np.ascontiguousarray(image)
    digest = hashlib.sha256(f"{image.shape}|{image.dtype}|".encode() + image.tobytes())
    grey = image if image.ndim == 2 else cv2.cvtColor(image[..., :3], cv2.COLOR_BGR2GRAY)
    small = area_mean(grey, 9, 8)
    bits = (small[:, 1:] > small[:, :-1]).ravel()
    value = int("".join("1" if b else "0" for b in bits), 2)
    return digest.hexdigest(), f"{value:016x}"


def dhash_distance(a: str, b: str) -> int:
    """Bits in which two difference hashes differ (0..64)."""
    return bin(int(a, 16) ^ int(b, 16)).count("1")
