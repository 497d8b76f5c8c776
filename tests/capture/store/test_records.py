"""Frame records: the optional ``image_name`` field, and records written before it existed."""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import numpy as np
import pytest

from armcal.capture.store.records import (
    FrameRecord,
    decode_record,
    encode_record,
    frame_from_dict,
)
from armcal.capture.store.session import SessionHeader, SessionWriter, load_session
from armcal.core.errors import InputError
from armcal.core.transforms import T_from_ur_pose
from armcal.solver.board import BoardSpec

BOARD = BoardSpec("checkerboard", (9, 6), 0.025)
POSE = T_from_ur_pose([0.4, -0.2, 0.3, 0.1, 3.0, 0.05])


def _old_line(body: dict) -> str:
    """A ``records.jsonl`` line as armcal wrote it before ``image_name``: the CRC-32 of the
    canonical JSON of the record without ``crc`` (computed here, not by the code under test)."""
    full = {"kind": "frame", **body}
    canonical = json.dumps(full, sort_keys=True, separators=(",", ":"), allow_nan=False)
    full["crc"] = f"{zlib.crc32(canonical.encode('utf-8')):08x}"
    return json.dumps(full, sort_keys=True, separators=(",", ":"))


def _old_body(image_sha256: str = "0" * 64) -> dict:
    return {"index": 1, "id": "f0001", "image": "frames/f0001.png",
            "image_sha256": image_sha256, "T_base_tcp": POSE.tolist(), "joints": None,
            "tcp_offset": None, "robot_time": None, "camera_time": None,
            "wall_time": "2024-05-01T10:00:00Z", "plan_index": None,
            "source": "poses.csv line 2; image im_1.png"}


def test_a_record_written_before_image_name_verifies_and_loads():
    data = decode_record(_old_line(_old_body()), "records.jsonl line 1")
    frame = frame_from_dict(data, "records.jsonl line 1")
    assert frame.image_name is None
    assert frame.source == "poses.csv line 2; image im_1.png"
    np.testing.assert_allclose(frame.T_base_tcp, POSE)


def test_a_record_without_image_name_encodes_as_before():
    """A frame without the field (a captured one) is the same line it always was."""
    frame = frame_from_dict(_old_body(), "x")
    assert "image_name" not in frame.to_dict()
    assert encode_record("frame", frame.to_dict()) == _old_line(frame.to_dict())


def test_image_name_round_trips_and_is_covered_by_the_crc():
    frame = FrameRecord(1, "f0001", "frames/f0001.png", "0" * 64, POSE,
                        source="poses.csv line 2", image_name="im_1.png")
    line = encode_record("frame", frame.to_dict())
    back = frame_from_dict(decode_record(line, "l"), "l")
    assert back.image_name == "im_1.png" and back.source == "poses.csv line 2"
    with pytest.raises(InputError, match="checksum mismatch"):
        decode_record(line.replace("im_1.png", "im_2.png"), "l")


def test_image_name_must_be_text():
    body = {**_old_body(), "image_name": 3}
    with pytest.raises(InputError, match="'image_name' must be text"):
        frame_from_dict(decode_record(_old_line(body), "records.jsonl line 1"),
                        "records.jsonl line 1")


def test_a_session_of_old_records_loads_and_verifies(tmp_path: Path):
    """A whole session whose records.jsonl was written the old way: frames verified against
    their checksums, no image name."""
    writer = SessionWriter.create(tmp_path / "s", SessionHeader(setup="eye-to-hand",
                                                                 board=BOARD))
    written = writer.add_frame(np.full((48, 64), 90, np.uint8), POSE)
    records = tmp_path / "s" / "records.jsonl"
    lines = [line for line in records.read_text().splitlines()
             if json.loads(line)["kind"] != "frame"]
    lines.append(_old_line(_old_body(written.image_sha256)))
    records.write_text("\n".join(lines) + "\n")
    session = load_session(tmp_path / "s")
    assert [f.id for f in session.frames] == ["f0001"]
    assert session.frames[0].image_name is None
    assert session.frames[0].image_sha256 == written.image_sha256
