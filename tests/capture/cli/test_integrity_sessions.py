"""Issue 12, faults in sessions and calibrations: nothing wrong passes as good (frames a solve saw
in another session, another board, size or cell, poses paired with the wrong images, damaged
frames). OS-level faults are in test_integrity_faults.py."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from armcal.capture.store.session import load_session
from armcal.core.errors import InputError
from armcal.core.transforms import ur_pose_of

from .integrity_helpers import (
    copy_session,
    export_session,
    first_error,
    import_into,
    run,
    write_csv,
)

# ---- validation only on frames the solve never saw -------------------------------------------

@pytest.mark.parametrize("fmt,why", [("png", "is the image of solve frame f0001"),
                                     ("png9", "is the picture of solve frame f0001"),
                                     ("jpg", "is the pose and view of solve frame f0001")])
def test_validate_refuses_the_solves_frames_in_a_new_session(solved, rendered_session, tmp_path,
                                                             fmt, why):
    exported = export_session(rendered_session, tmp_path / "user", fmt)
    code, output = import_into(exported, tmp_path / "again")
    assert code == 0, output
    code, output = run("validate", solved, tmp_path / "again")
    assert code == 2, output                                 # was: PASS, exit 0
    line = first_error(output)
    assert "14 of 14 frames were already seen by the solve of" in line
    assert f"f0001 {why}" in line and "validate on a session of fresh poses" in line


def test_validate_on_fresh_frames_is_not_refused(solved, held_out_session):
    code, output = run("validate", solved, held_out_session)
    assert code in (0, 1) and output.startswith(("PASS", "FAIL")), output


def _croppedcopy_session(session_dir: Path, out: Path) -> Path:
    """The session's frames cut to 1200x700 px, re-imported."""
    session = load_session(session_dir)
    (out / "images").mkdir(parents=True)
    rows = []
    for frame in session.frames:
        cv2.imwrite(str(out / "images" / f"{frame.id}.png"), session.read_image(frame)[:700, :1200])
        rows.append(f"{frame.id}.png," + ",".join(repr(float(v))
                                                  for v in ur_pose_of(frame.T_base_tcp)))
    write_csv(out / "poses.csv", rows)
    (out / "board.yaml").write_text(yaml.safe_dump(session.header.board.to_dict()))
    code, output = import_into(out, out / "session")
    assert code == 0, output
    return out / "session"


@pytest.mark.parametrize("change,expected", [
    ("board", "the session's board is a checkerboard 9x6, 30 mm squares, the calibration was "
              "solved with a checkerboard 9x6, 25 mm squares"),
    ("image size", "the session's images are 1200x700 px, the calibration's camera 1280x720 px"),
    ("cell", "the session's robot is 'ur 10.0.0.7', the calibration's 'ur 10.0.0.5'"),
])
def test_validate_against_another_board_size_or_cell_exits_2(solved, held_out_session, tmp_path,
                                                             change, expected):
    calibration = solved
    if change == "image size":
        session = _croppedcopy_session(held_out_session, tmp_path / "cropped")
    else:
        session = copy_session(held_out_session, tmp_path / "s")
        header = yaml.safe_load((session / "session.yaml").read_text())
        if change == "board":
            header["board"]["square_size"] = 0.03
        else:
            header["robot"] = {"driver": "ur", "ur": {"host": "10.0.0.7"}}
            data = yaml.safe_load(solved.read_text())
            data["cell"] = {"robot": "ur 10.0.0.5"}
            calibration = tmp_path / "calibration.yaml"
            calibration.write_text(yaml.safe_dump(data, sort_keys=False))
        (session / "session.yaml").write_text(yaml.safe_dump(header, sort_keys=False))
    code, output = run("validate", calibration, session)
    assert code == 2, output                                 # was: 1 "failed validation"
    assert expected in first_error(output)


def test_a_hand_edited_translation_is_refused_by_validate_and_report(solved, held_out_session,
                                                                     rendered_session, tmp_path):
    data = yaml.safe_load(solved.read_text())
    data["T_base_camera"]["translation_m"][0] += 0.002       # 2 mm, matrix left as it was
    edited = tmp_path / "edited.yaml"
    edited.write_text(yaml.safe_dump(data, sort_keys=False))
    for args in (["validate", edited, held_out_session],
                 ["report", rendered_session, "--calibration", edited, "--out", tmp_path / "r"]):
        code, output = run(*args)
        assert code == 2, output
        assert "'T_base_camera.translation_m'" in first_error(output)
        assert "disagrees with 'T_base_camera.matrix'" in output


@pytest.mark.parametrize("case,expected", [
    ("calibration of another session", "is not the calibration of"),
    ("validation on another board", "the session's board is a checkerboard 9x6, 30 mm"),
    ("validation on the solve's own frames", "14 of 14 frames were already seen by the solve"),
])
def test_report_with_another_cells_calibration_or_validation_exits_2(
        solved, rendered_session, held_out_session, tmp_path, case, expected):
    if case == "calibration of another session":
        args = ["report", held_out_session, "--calibration", solved]
    elif case == "validation on another board":
        other = copy_session(held_out_session, tmp_path / "v")
        header = yaml.safe_load((other / "session.yaml").read_text())
        header["board"]["square_size"] = 0.03
        (other / "session.yaml").write_text(yaml.safe_dump(header, sort_keys=False))
        args = ["report", rendered_session, "--calibration", solved, "--validation", other]
    else:
        exported = export_session(rendered_session, tmp_path / "user")
        assert import_into(exported, tmp_path / "again")[0] == 0
        args = ["report", rendered_session, "--calibration", solved, "--validation",
                tmp_path / "again"]
    code, output = run(*args, "--out", tmp_path / "report")
    assert code == 2, output                                 # was: exit 0, a note at most
    assert expected in first_error(output)
    assert not (tmp_path / "report" / "index.html").exists()


# ---- damaged frames ----------------------------------------------------------------------------

@pytest.mark.parametrize("damage", ["bit flip", "zero bytes", "swapped"])
@pytest.mark.parametrize("command", ["detect", "solve"])
def test_a_damaged_frame_is_exit_2_naming_it_never_a_cached_detection(rendered_session,
                                                                     tmp_path, damage, command):
    session = copy_session(rendered_session, tmp_path / "s")
    assert run("detect", session)[0] == 0                    # every frame is cached now
    target = session / "frames" / "f0005.png"
    if damage == "bit flip":
        data = bytearray(target.read_bytes())
        data[len(data) // 2] ^= 0x04
        target.write_bytes(bytes(data))
    elif damage == "zero bytes":
        target.write_bytes(b"")
    else:
        target.write_bytes((session / "frames" / "f0006.png").read_bytes())
    code, output = run(command, session, *(["--bootstrap", "0"] if command == "solve" else []))
    assert code == 2, output
    line = first_error(output)
    assert "records.jsonl line 5: image frames/f0005.png of frame f0005" in line
    # no detection from the cache: no per-frame table, no corner counts (a path may hold "54")
    assert "corners" not in output and "f0005 │" not in output


def test_a_frame_changed_after_loading_is_never_detected_or_cached(rendered_session, tmp_path):
    from armcal.capture.workflows.detection import detect_session

    session_dir = copy_session(rendered_session, tmp_path / "s")
    shutil.rmtree(session_dir / "cache", ignore_errors=True)
    session = load_session(session_dir)
    target = session_dir / "frames" / "f0002.png"
    target.write_bytes((session_dir / "frames" / "f0003.png").read_bytes())
    with pytest.raises(InputError, match="f0002.png: the frame changed after the session was "
                                         "loaded"):
        detect_session(session, frames=session.frames[:3], workers=1)


# ---- poses paired with the wrong images ------------------------------------------------------

def _shift(names, poses):
    return list(zip(names, poses[1:] + poses[:1]))


def _shuffle(names, poses):
    order = np.random.default_rng(1).permutation(len(poses))
    return list(zip(names, [poses[k] for k in order]))


def _replace_one(names, poses):
    return list(zip(names, poses[:6] + [poses[2]] + poses[7:]))


@pytest.mark.parametrize("rows,code,expected", [
    (_shuffle, 2, "the poses look shuffled against the images"),
    (_shift, 2, "the poses fit the images shifted by one row: each image's pose is in the row "
                "before its own"),
    (_replace_one, 0, "warning: frame f0007 detects the board well but disagrees with its robot "
                      "pose"),
])
def test_poses_paired_with_the_wrong_images_are_named(rendered_session, tmp_path, rows, code,
                                                      expected):
    exported = export_session(rendered_session, tmp_path / "user", rows=rows)
    assert import_into(exported, tmp_path / "s")[0] == 0
    result_code, output = run("solve", tmp_path / "s", "--bootstrap", "0", "--folds", "0")
    assert result_code == code, output
    assert expected in output
    if rows is _replace_one:  # and the solve's outlier rejection removes it
        assert "frame f0007 rejected: " in output, output
    assert "usable frames" not in output and "fewer than" not in output
    if code == 2:
        line = first_error(output)
        assert "14 of 14 frames detect the board well but disagree with their robot poses" in line
        assert "frames f0001, f0002" in line


# ---- small sessions and cross-validation ------------------------------------------------------

@pytest.mark.parametrize("n,options,expected", [
    (3, [], "cross-validation skipped: 3 used frames leave fewer than 3 to solve on"),
    (5, ["--folds", "2", "--bootstrap", "20"],
     "cross-validation with 3 folds instead of 2: 5 used frames"),
    # 3 frames resample into few solvable sets: the Jacobian's error bars, said so
    (3, ["--bootstrap", "10"], "bootstrap failed: only"),
])
def test_a_small_session_solves_with_a_note_on_cross_validation(rendered_session, tmp_path, n,
                                                               options, expected):
    exported = export_session(rendered_session, tmp_path / "user")
    write_csv(exported / "poses.csv", (exported / "poses.csv").read_text().splitlines()[1:n + 1])
    assert import_into(exported, tmp_path / "s")[0] == 0
    code, output = run("solve", tmp_path / "s", *options)   # [] : the defaults, 5 folds
    assert code == 0, output                                 # was: exit 2 from the folds
    assert expected in output
    warnings = yaml.safe_load((tmp_path / "s" / "calibration.yaml").read_text())["warnings"]
    assert any(w.startswith(expected) for w in warnings)
