"""Issue 12, faults in sessions and calibrations: nothing wrong passes as good (frames a solve saw
in another session, another board, size or cell, poses paired with the wrong images, damaged
frames), and every OS-level fault (read-only folder, full disk, a kill) is one line with exit 1
or leaves nothing a later command accepts."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from armcal.capture.store.session import load_session
from armcal.core.errors import InputError
from armcal.core.transforms import ur_pose_of

from ..faults import fill_disk, read_only, small_disk
from .integrity_helpers import export_session, first_error, import_into, run, write_csv


@pytest.fixture(scope="module")
def solved(rendered_session, tmp_path_factory):
    """The calibration of the rendered session (fast solve)."""
    out = tmp_path_factory.mktemp("solved") / "calibration.yaml"
    code, output = run("solve", rendered_session, "-o", out, "--bootstrap", "0", "--folds", "0")
    assert code == 0, output
    return out


def _copy(session: Path, to: Path) -> Path:
    return shutil.copytree(session, to, ignore=shutil.ignore_patterns("calibration.yaml",
                                                                     "report"))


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


def _cropped_copy(session_dir: Path, out: Path) -> Path:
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
        session = _cropped_copy(held_out_session, tmp_path / "cropped")
    else:
        session = _copy(held_out_session, tmp_path / "s")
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
        other = _copy(held_out_session, tmp_path / "v")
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
    session = _copy(rendered_session, tmp_path / "s")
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

    session_dir = _copy(rendered_session, tmp_path / "s")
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


# ---- OS-level faults: one line, exit 1, naming the path --------------------------------------

def test_a_read_only_session_detects_and_solve_names_the_file(rendered_session, tmp_path):
    session = _copy(rendered_session, tmp_path / "ro" / "s")
    shutil.rmtree(session / "cache", ignore_errors=True)
    with read_only(tmp_path / "ro"):
        code, output = run("detect", session)
        assert code == 0, output
        assert "warning: detections not cached: cannot write" in output
        assert "board found in 14 of 14 frames" in output
        code, output = run("solve", session, "--bootstrap", "0", "--folds", "0")
        assert code == 1, output
        line = first_error(output)
        assert line.startswith(f"error: {session / 'calibration.yaml'}: ")
        assert "read-only" in line or "permission denied" in line


def test_a_full_disk_at_import_is_one_line_and_leaves_nothing(rendered_session, tmp_path,
                                                              monkeypatch):
    exported = export_session(rendered_session, tmp_path / "user")
    disk = tmp_path / "disk"
    with small_disk(disk, 2048, monkeypatch):
        code, output = import_into(exported, disk / "s")
        assert code == 1, output
        line = first_error(output)
        assert line.startswith(f"error: {disk / 's'}") and "no space left on the device" in line
        assert not list(disk.iterdir())                     # no session, no hidden staging


def test_a_full_disk_at_solve_is_one_line_naming_the_calibration(rendered_session, tmp_path,
                                                                 monkeypatch):
    disk = tmp_path / "disk"
    with small_disk(disk, 32768, monkeypatch) as how:
        session = _copy(rendered_session, disk / "s")
        assert run("detect", session)[0] == 0
        if how == "tmpfs":
            fill_disk(disk)
        else:
            monkeypatch.setattr(os, "write", _enospc(os.write))
        code, output = run("solve", session, "--bootstrap", "0", "--folds", "0")
    assert code == 1, output
    assert first_error(output) == (f"error: {session / 'calibration.yaml'}: no space left on the "
                                   "device: free some space or write elsewhere")


def _enospc(real):
    import errno

    def write(fd, data):
        if fd > 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd, data)
    return write


def test_a_killed_import_leaves_nothing_a_command_accepts(rendered_session, tmp_path):
    exported = export_session(rendered_session, tmp_path / "user")
    script = textwrap.dedent("""
        import os, signal, sys
        from pathlib import Path
        from armcal.capture.store.importer import import_session
        from armcal.capture.store.yaml_io import load_board
        def progress(done, total):
            if done == 3:
                os.kill(os.getpid(), signal.SIGKILL)
        a = [Path(p) for p in sys.argv[1:]]
        import_session(a[0], a[1], load_board(a[2]), a[3], progress=progress)
    """)
    out = tmp_path / "s"
    killed = subprocess.run([sys.executable, "-c", script, exported / "images",
                             exported / "poses.csv", exported / "board.yaml", out],
                            capture_output=True, timeout=120, check=False)
    assert killed.returncode == -signal.SIGKILL
    staged = list(tmp_path.glob(".s.importing-*"))
    assert len(staged) == 1 and not out.exists()
    for command in ("solve", "detect", "intrinsics"):
        code, output = run(command, staged[0] / "session")
        assert code == 2, output
        assert "an import into this folder was interrupted and never finished" in \
            first_error(output)
    code, output = import_into(exported, out)
    assert code == 0, output
    assert f"warning: removed {staged[0]}, left by an import that was interrupted" in output
    assert not list(tmp_path.glob(".s.importing-*"))


def _children(pid: int) -> set[int]:
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_bootstrap_workers_do_not_outlive_a_killed_solve(rendered_session, tmp_path):
    session = _copy(rendered_session, tmp_path / "s")
    assert run("detect", session)[0] == 0                    # only the bootstrap starts workers
    proc = subprocess.Popen([sys.executable, "-m", "armcal", "solve", str(session), "-o",
                             str(tmp_path / "c.yaml"), "--bootstrap", "5000", "--workers", "2",
                             "--bootstrap-method", "re-solve", "--folds", "0"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline, workers = time.monotonic() + 120, set()
        while time.monotonic() < deadline and len(workers) < 2 and proc.poll() is None:
            workers = _children(proc.pid)
            time.sleep(0.2)
        assert len(workers) >= 2, "the bootstrap did not start its workers"
    finally:
        proc.kill()
        proc.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.1)
    left = [p for p in workers if _alive(p)]
    for pid in left:                                         # do not leave them running
        os.kill(pid, signal.SIGKILL)
    assert not left, "workers outlived the killed solve"


# ---- nothing else reaches the user as a traceback ---------------------------------------------

def test_an_unexpected_error_is_one_line_exit_1(rendered_session, monkeypatch):
    import armcal.capture.workflows.offline as offline

    def broken(*_args, **_kwargs):
        np.log(np.zeros(3))                                  # a numpy RuntimeWarning first
        raise KeyError("intrinsics")

    monkeypatch.setattr(offline, "solve_session", broken)
    code, output = run("solve", rendered_session)
    assert code == 1
    assert output.strip().splitlines() == [
        "error: internal error (a bug in armcal, please report it): KeyError: 'intrinsics'; "
        "ARMCAL_DEBUG=1 shows the traceback"]


def test_report_warns_about_a_validation_folder_it_cannot_use(solved, rendered_session,
                                                              tmp_path):
    session = _copy(rendered_session, tmp_path / "s")
    shutil.copyfile(solved, session / "calibration.yaml")
    exported = export_session(rendered_session, tmp_path / "user")
    assert import_into(exported, session / "validation")[0] == 0   # the solve's own frames
    code, output = run("report", session)
    assert code == 0, output
    warnings = [line for line in output.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1, output                        # once, not once per load
    assert f"found {session / 'validation'} but could not validate on it" in warnings[0]
    assert "14 of 14 frames were already seen by the solve" in warnings[0]


def test_a_frame_deleted_during_a_run_names_the_file(rendered_session, tmp_path):
    from armcal.capture.workflows.detection import detect_session

    session_dir = _copy(rendered_session, tmp_path / "s")
    shutil.rmtree(session_dir / "cache", ignore_errors=True)
    session = load_session(session_dir)
    (session_dir / "frames" / "f0002.png").unlink()
    with pytest.raises(FileNotFoundError) as info:
        detect_session(session, frames=session.frames[:3], workers=2)
    assert info.value.filename == str(session_dir / "frames" / "f0002.png")
    from armcal.capture.cli.terminal import os_error_line

    assert os_error_line(info.value) == (f"{session_dir / 'frames' / 'f0002.png'}: no such file "
                                         "or folder (was it moved or deleted meanwhile?)")


def test_files_armcal_writes_respect_the_umask(solved, rendered_session, tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    expected = 0o666 & ~umask
    exported = export_session(rendered_session, tmp_path / "user")
    assert import_into(exported, tmp_path / "s")[0] == 0
    for path in (solved, tmp_path / "s" / "session.yaml", tmp_path / "s" / "records.jsonl",
                 tmp_path / "s" / "frames" / "f0001.png"):
        assert path.stat().st_mode & 0o777 == expected, path   # was 0o600 for atomic writes
