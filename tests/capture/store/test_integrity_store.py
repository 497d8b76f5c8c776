"""Integrity of what the store reads and writes (issue 12): limits before parsing, frames checked
against their checksums (once, cached), paths kept inside their folders, writes that respect the
umask and name the file on OS errors, decoder chatter folded into the error."""

from __future__ import annotations

import errno
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

import armcal.capture.store.verify as verify
from armcal.capture.store.atomic import write_atomic
from armcal.capture.store.images import decode_image, fingerprint
from armcal.capture.store.records import encode_record
from armcal.capture.store.session import SessionHeader, SessionWriter, encode_png, load_session
from armcal.capture.store.yaml_io import load_board, load_yaml
from armcal.core.errors import InputError
from armcal.core.transforms import T_from_ur_pose
from armcal.solver.board import BoardSpec

from ..faults import small_disk

BOARD = BoardSpec("checkerboard", (9, 6), 0.025)


def _session(path: Path, n: int = 3) -> Path:
    writer = SessionWriter.create(path, SessionHeader(setup="eye-to-hand", board=BOARD))
    rng = np.random.default_rng(0)
    for k in range(n):
        writer.add_frame(rng.integers(0, 255, (40, 60), dtype=np.uint8),
                         T_from_ur_pose([0.4 + 0.01 * k, -0.2, 0.3, 0.1, 3.0, 0.05 * k]))
    return path


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in (path / "records.jsonl").read_text().splitlines()]


def _rewrite_records(path: Path, records: list[dict]) -> None:
    """Records edited with a recomputed checksum (what a careful hand edit produces)."""
    lines = []
    for rec in records:
        body = {k: v for k, v in rec.items() if k not in ("kind", "crc")}
        lines.append(encode_record(rec["kind"], body))
    (path / "records.jsonl").write_text("\n".join(lines) + "\n")


# ---- YAML and file-size limits ---------------------------------------------------------------

def _alias_bomb(levels: int = 9) -> str:
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, levels)]
    return "\n".join(lines + ["type: checkerboard", "square_size: 0.025",
                              f"inner_corners: *a{levels - 1}"]) + "\n"


def test_yaml_alias_bomb_fails_fast_without_expanding(tmp_path):
    path = tmp_path / "board.yaml"
    path.write_text(_alias_bomb())           # 10**9 values once expanded
    start = time.monotonic()
    with pytest.raises(InputError) as info:
        load_board(path)
    assert time.monotonic() - start < 1.0
    message = str(info.value)
    assert "expands to more than" in message and len(message) < 300


def test_small_alias_fan_out_as_inner_corners_is_refused_for_a_board(tmp_path):
    # 10**5 values: below the generic limit, far above what a board file holds
    path = tmp_path / "board.yaml"
    path.write_text(_alias_bomb(5))
    with pytest.raises(InputError, match="board file expands to more than 10000 values"):
        load_board(path)


def test_recursive_alias_is_refused(tmp_path):
    path = tmp_path / "board.yaml"
    path.write_text("type: checkerboard\ninner_corners: &x [9, *x]\nsquare_size: 0.025\n")
    with pytest.raises(InputError, match="line 2: a YAML alias refers to a value that contains"):
        load_board(path)


def test_deep_nesting_is_one_line(tmp_path):
    path = tmp_path / "cal.yaml"
    path.write_text("a: " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(InputError, match="not valid YAML|nests more than"):
        load_yaml(path, "calibration file")


def test_a_23_mb_board_file_is_refused_before_parsing(tmp_path):
    path = tmp_path / "board.yaml"
    with open(path, "w") as fh:
        fh.write("type: checkerboard\nsquare_size: 0.025\ninner_corners: [9, 6]\nnotes:\n")
        fh.write("  - 0123456789012345678901234567890123456789\n" * 550_000)
    assert path.stat().st_size > 23e6
    start = time.monotonic()
    with pytest.raises(InputError, match=r"board file is 2\d\.\d MB, more than the 64 kB"):
        load_board(path)
    assert time.monotonic() - start < 0.5


def test_a_folder_given_as_a_yaml_file_says_so(tmp_path):
    with pytest.raises(InputError, match="is a folder, expected a board file"):
        load_board(tmp_path)


# ---- frames verified against their checksums -------------------------------------------------

@pytest.mark.parametrize("damage", ["bit flip", "zero bytes", "swapped", "missing"])
def test_a_damaged_frame_is_named_on_load(tmp_path, damage):
    path = _session(tmp_path / "s")
    load_session(path)                                    # verified and cached once
    target = path / "frames" / "f0002.png"
    if damage == "bit flip":
        data = bytearray(target.read_bytes())
        data[len(data) // 2] ^= 0x01
        target.write_bytes(bytes(data))
    elif damage == "zero bytes":
        target.write_bytes(b"")
    elif damage == "swapped":
        target.write_bytes((path / "frames" / "f0001.png").read_bytes())
    else:
        target.unlink()
    with pytest.raises(InputError) as info:
        load_session(path)
    message = str(info.value)
    assert "records.jsonl line 2" in message and "frame f0002" in message
    assert {"bit flip": "does not match its recorded checksum", "zero bytes": "empty (0 bytes)",
            "swapped": "does not match its recorded checksum",
            "missing": "is missing"}[damage] in message


def test_frames_are_hashed_once_then_trusted_by_size_mtime_ctime(tmp_path, monkeypatch):
    path = _session(tmp_path / "s")
    calls = []
    real = verify.file_sha256
    monkeypatch.setattr(verify, "file_sha256", lambda p: calls.append(p) or real(p))
    load_session(path)
    assert len(calls) == 3                                # the first load hashes every frame
    load_session(path)
    assert len(calls) == 3                                # later loads only stat them
    # same size, mtime set back: the change still shows in ctime, and is caught
    target = path / "frames" / "f0003.png"
    st = target.stat()
    data = bytearray(target.read_bytes())
    data[-20] ^= 0xFF
    target.write_bytes(bytes(data))
    os.utime(target, ns=(st.st_atime_ns, st.st_mtime_ns))
    with pytest.raises(InputError, match="f0003 does not match its recorded checksum"):
        load_session(path)


def test_a_read_only_session_still_loads(tmp_path, monkeypatch):
    path = _session(tmp_path / "s")

    def refuse(*_args, **_kwargs):
        raise PermissionError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(verify, "write_text_atomic", refuse)
    assert len(load_session(path).frames) == 3


@pytest.mark.parametrize("image", ["/etc/hostname", "../outside.png", "frames/../../x.png"])
def test_a_record_pointing_outside_the_session_is_refused(tmp_path, image):
    path = _session(tmp_path / "s")
    (tmp_path / "outside.png").write_bytes((path / "frames" / "f0001.png").read_bytes())
    records = _records(path)
    records[0]["image"] = image
    _rewrite_records(path, records)
    with pytest.raises(InputError, match="records.jsonl line 1: image of frame f0001 .*"
                                         "(must be a path relative to|points outside)"):
        load_session(path)


def test_a_symlink_out_of_the_session_is_refused(tmp_path):
    path = _session(tmp_path / "s")
    outside = tmp_path / "elsewhere.png"
    outside.write_bytes((path / "frames" / "f0001.png").read_bytes())
    (path / "frames" / "f0001.png").unlink()
    (path / "frames" / "f0001.png").symlink_to(outside)
    with pytest.raises(InputError, match="points outside"):
        load_session(path)


def test_two_records_naming_one_file_are_refused(tmp_path):
    path = _session(tmp_path / "s")
    records = _records(path)
    records[1]["image"] = "frames/./f0001.png"
    records[1]["image_sha256"] = records[0]["image_sha256"]
    _rewrite_records(path, records)
    with pytest.raises(InputError, match="line 2: frame f0002 names the image "
                                         "frames/./f0001.png, which frame f0001 names too"):
        load_session(path)


# ---- atomic writes ---------------------------------------------------------------------------

@pytest.mark.parametrize("umask,expected", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_atomic_writes_respect_the_umask(tmp_path, umask, expected):
    old = os.umask(umask)
    try:
        write_atomic(tmp_path / "new.yaml", b"x: 1\n")
        plain = tmp_path / "plain.txt"
        plain.write_text("x")
    finally:
        os.umask(old)
    assert (tmp_path / "new.yaml").stat().st_mode & 0o777 == expected
    assert plain.stat().st_mode & 0o777 == expected          # like any normal file


def test_an_atomic_rewrite_keeps_the_file_mode(tmp_path):
    target = tmp_path / "calibration.yaml"
    target.write_text("old")
    target.chmod(0o640)
    write_atomic(target, b"new")
    assert target.stat().st_mode & 0o777 == 0o640 and target.read_bytes() == b"new"


def test_a_full_disk_names_the_target_and_leaves_the_old_file(tmp_path, monkeypatch):
    disk = tmp_path / "disk"
    with small_disk(disk, 64, monkeypatch):
        target = disk / "calibration.yaml"
        write_atomic(target, b"old\n")
        with pytest.raises(OSError) as info:
            write_atomic(target, b"x" * 200_000)
        assert info.value.errno == errno.ENOSPC and info.value.filename == str(target)
        assert target.read_bytes() == b"old\n"
        assert [p.name for p in disk.iterdir()] == ["calibration.yaml"]   # no temporary left


# ---- images ------------------------------------------------------------------------------------

def test_libpng_chatter_is_folded_into_the_one_line(capfd):
    png = encode_png(np.random.default_rng(2).integers(0, 255, (200, 300), dtype=np.uint8))
    with pytest.raises(InputError) as info:
        decode_image(png[: len(png) // 2], "frames/f0001.png")
    out, err = capfd.readouterr()
    assert err == "" and out == ""                        # nothing printed by libpng itself
    assert "cannot decode the image (libpng error" in str(info.value)


def test_an_image_header_claiming_gigapixels_is_refused_before_decoding():
    png = bytearray(encode_png(np.zeros((4, 4), np.uint8)))
    png[16:24] = (200_000).to_bytes(4, "big") + (100_000).to_bytes(4, "big")
    with pytest.raises(InputError, match="claims 200000x100000 pixels"):
        decode_image(bytes(png), "big.png")


def test_fingerprints_recognise_the_picture_after_a_lossy_resave():
    import cv2

    rng = np.random.default_rng(3)
    image = cv2.GaussianBlur(rng.integers(0, 255, (120, 160), dtype=np.uint8), (0, 0), 6)
    resaved = cv2.imdecode(cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 80])[1],
                           cv2.IMREAD_UNCHANGED)
    other = cv2.GaussianBlur(rng.integers(0, 255, (120, 160), dtype=np.uint8), (0, 0), 6)
    from armcal.capture.store.images import dhash_distance

    (p1, d1), (p2, d2), (_, d3) = fingerprint(image), fingerprint(resaved), fingerprint(other)
    assert p1 != p2 and dhash_distance(d1, d2) <= 6 < dhash_distance(d1, d3)


def test_area_mean_is_opencvs_area_resize():
    """The fingerprint's 9x8 cell means (from the integral image) against cv2.resize with
    INTER_AREA, which they replace: equal to float32 rounding on frames of many sizes, so a
    difference hash made before is made again."""
    import cv2

    from armcal.capture.store.images import area_mean

    rng = np.random.default_rng(8)
    for k in range(60):
        h, w = (int(v) for v in rng.integers(8, 1100, 2))
        grey = rng.integers(0, 256, (h, w)).astype(np.uint8)
        if k % 2:
            grey = cv2.GaussianBlur(grey, (0, 0), 6)
        ref = cv2.resize(grey.astype(np.float32), (9, 8), interpolation=cv2.INTER_AREA)
        assert np.abs(area_mean(grey, 9, 8) - ref).max() < 1e-3, (h, w)
    flat = np.full((720, 1280), 77, np.uint8)
    assert fingerprint(flat)[1] == "0000000000000000"   # equal cells compare equal
