"""Session store: round trip, validation that names the bad record, torn writes, resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from armcal.capture.store.records import decode_record, encode_record
from armcal.capture.store.session import SessionHeader, SessionWriter, load_session
from armcal.core.errors import InputError
from armcal.core.transforms import T_from_ur_pose
from armcal.solver.board import BoardSpec

BOARD = BoardSpec("checkerboard", (9, 6), 0.025)


def _image(value: int) -> np.ndarray:
    img = np.zeros((48, 64), np.uint8)
    img[:, : value % 64] = 200
    return img


def _pose(k: int) -> np.ndarray:
    return T_from_ur_pose([0.4 + 0.01 * k, -0.2, 0.3, 0.1, 3.0, 0.05 * k])


def _new_session(path: Path, n: int) -> SessionWriter:
    writer = SessionWriter.create(path, SessionHeader(setup="eye-to-hand", board=BOARD))
    for k in range(n):
        writer.add_frame(_image(k), _pose(k), joints=np.arange(6) * 0.1 * k,
                         tcp_offset=np.zeros(6), robot_time=float(k), camera_time=k + 0.01,
                         plan_index=k, source="test")
    return writer


def test_round_trip_keeps_every_field(tmp_path):
    _new_session(tmp_path / "s", 3).add_skip(3, "IK has no solution")
    session = load_session(tmp_path / "s")
    assert [f.id for f in session.frames] == ["f0001", "f0002", "f0003"]
    assert session.header.setup == "eye-to-hand" and session.header.board == BOARD
    np.testing.assert_allclose(session.frames[2].T_base_tcp, _pose(2), atol=1e-12)
    np.testing.assert_allclose(session.frames[2].joints, np.arange(6) * 0.2)
    assert session.frames[1].camera_time == pytest.approx(1.01)
    assert session.skips[0].reason == "IK has no solution"
    np.testing.assert_array_equal(session.read_image(session.frames[2]), _image(2))
    assert session.warnings == []


def test_images_are_lossless_png(tmp_path):
    rng = np.random.default_rng(1)
    noisy = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    writer = SessionWriter.create(tmp_path / "s", SessionHeader(setup="eye-in-hand", board=BOARD))
    frame = writer.add_frame(noisy, np.eye(4))
    assert frame.image.endswith(".png")
    np.testing.assert_array_equal(load_session(tmp_path / "s").read_image(frame), noisy)


def test_image_size_comes_from_the_png_header_and_is_checked(tmp_path):
    writer = SessionWriter.create(tmp_path / "s", SessionHeader(setup="eye-in-hand", board=BOARD))
    grey = writer.add_frame(np.zeros((37, 53), np.uint8), np.eye(4))
    colour = writer.add_frame(np.zeros((41, 29, 3), np.uint8), np.eye(4))
    session = load_session(tmp_path / "s")
    assert session.image_size(grey) == (53, 37) and session.image_size(colour) == (29, 41)
    path = session.image_path(colour)
    path.write_bytes(path.read_bytes()[:-1] + b"x")          # changed after the load
    with pytest.raises(InputError, match="no longer matches its recorded checksum"):
        session.image_size(colour)


def test_create_refuses_a_non_empty_folder(tmp_path):
    _new_session(tmp_path / "s", 1)
    with pytest.raises(InputError, match="already exists"):
        SessionWriter.create(tmp_path / "s", SessionHeader(setup="eye-to-hand", board=BOARD))


def test_torn_last_record_is_ignored_with_a_warning_and_cut_on_resume(tmp_path):
    _new_session(tmp_path / "s", 2)
    records = tmp_path / "s" / "records.jsonl"
    with open(records, "ab") as fh:
        fh.write(b'{"kind":"frame","index":3,"id":"f00')  # a write interrupted mid-line
    session = load_session(tmp_path / "s")
    assert len(session.frames) == 2
    assert any("torn last record" in w for w in session.warnings)
    writer = SessionWriter.resume(tmp_path / "s")
    writer.add_frame(_image(9), _pose(9))
    resumed = load_session(tmp_path / "s")
    assert [f.id for f in resumed.frames] == ["f0001", "f0002", "f0003"]
    assert resumed.warnings == []
    assert list((tmp_path / "s").glob("records.jsonl.torn-*")), "torn bytes are kept aside"


def test_damaged_middle_record_is_named(tmp_path):
    _new_session(tmp_path / "s", 3)
    records = tmp_path / "s" / "records.jsonl"
    lines = records.read_text().splitlines()
    lines[1] = lines[1].replace('"index":2', '"index":7')  # checksum no longer matches
    records.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"records.jsonl line 2: checksum mismatch"):
        load_session(tmp_path / "s")


def test_bad_pose_in_record_is_named(tmp_path):
    _new_session(tmp_path / "s", 2)
    records = tmp_path / "s" / "records.jsonl"
    lines = records.read_text().splitlines()
    body = decode_record(lines[1], "x")
    body["T_base_tcp"][0][0] = 3.0  # not a rotation any more
    kind = body.pop("kind")
    lines[1] = encode_record(kind, body)
    records.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"line 2: T_base_tcp: rotation part is not orthonormal"):
        load_session(tmp_path / "s")


def test_missing_image_is_named(tmp_path):
    _new_session(tmp_path / "s", 2)
    (tmp_path / "s" / "frames" / "f0002.png").unlink()
    with pytest.raises(InputError, match=r"line 2: image frames/f0002.png of frame f0002 is"):
        load_session(tmp_path / "s")


def test_header_errors_name_the_key(tmp_path):
    _new_session(tmp_path / "s", 1)
    header = tmp_path / "s" / "session.yaml"
    header.write_text(header.read_text().replace("setup: eye-to-hand", "setup: eye-on-hand"))
    with pytest.raises(InputError, match=r"session.yaml: 'setup' must be one of"):
        load_session(tmp_path / "s")
    header.write_text("setup: [unclosed\n")
    with pytest.raises(InputError, match=r"session.yaml line \d+: not valid YAML"):
        load_session(tmp_path / "s")


WRITER = textwrap.dedent("""
    import sys, numpy as np
    from armcal.capture.store.session import SessionWriter, SessionHeader
    from armcal.solver.board import BoardSpec
    w = SessionWriter.resume({path!r})
    rng = np.random.default_rng(0)
    k = 0
    while True:
        img = rng.integers(0, 256, (120, 160), dtype=np.uint8)
        w.add_frame(img, np.eye(4), robot_time=float(k))
        print(len(w.frames), flush=True)
        k += 1
""")


def test_killed_writer_never_corrupts_the_session(tmp_path):
    """SIGKILL a writer process at random moments; every acknowledged frame survives."""
    path = tmp_path / "s"
    SessionWriter.create(path, SessionHeader(setup="eye-to-hand", board=BOARD))
    script = WRITER.format(path=str(path))
    rng = np.random.default_rng(7)
    acknowledged = 0
    for _round in range(6):
        proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                                text=True)
        time.sleep(0.6 + rng.uniform(0, 0.4))  # long enough to import and write some frames
        os.kill(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        printed = [int(x) for x in out.split()]
        session = load_session(path)  # must load, whatever moment the kill hit
        if printed:
            acknowledged = max(acknowledged, printed[-1])
        assert len(session.frames) >= acknowledged
        for frame in session.frames:
            assert (path / frame.image).stat().st_size > 0
    assert acknowledged > 0, "the writer never got to write a frame; the test proved nothing"
    ids = [f.id for f in load_session(path).frames]
    assert ids == [f"f{k:04d}" for k in range(1, len(ids) + 1)]


def test_record_lines_are_checksummed_json():
    line = encode_record("skip", {"plan_index": 3, "reason": "x"})
    assert json.loads(line)["crc"]
    assert decode_record(line, "w")["reason"] == "x"
    with pytest.raises(InputError, match="w: not valid JSON"):
        decode_record(line[:-3], "w")
