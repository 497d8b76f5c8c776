"""Issue 12, OS-level faults in sessions: a read-only folder, a full disk, a killed import or
solve, a file deleted mid-run, an unexpected error: each is one line with exit 1 naming the
path, or leaves nothing a later command accepts; files keep the umask's mode."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from armcal.capture.store.session import load_session

from ..faults import fill_disk, read_only, small_disk
from .integrity_helpers import (
    copy_session,
    export_session,
    first_error,
    import_into,
    run,
)

# ---- OS-level faults: one line, exit 1, naming the path --------------------------------------

def test_a_read_only_session_detects_and_solve_names_the_file(rendered_session, tmp_path):
    session = copy_session(rendered_session, tmp_path / "ro" / "s")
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
        session = copy_session(rendered_session, disk / "s")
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
    session = copy_session(rendered_session, tmp_path / "s")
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
    session = copy_session(rendered_session, tmp_path / "s")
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

    session_dir = copy_session(rendered_session, tmp_path / "s")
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
