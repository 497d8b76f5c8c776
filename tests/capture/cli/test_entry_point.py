"""The installed entry point itself (``main``), run in a subprocess as a user would run it."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _armcal(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "armcal", *args], capture_output=True,
                          text=True, timeout=120, check=False)


def test_help_lists_every_command():
    result = _armcal("--help")
    assert result.returncode == 0, result.stderr
    for command in ("import", "detect", "intrinsics", "solve", "validate", "report", "check",
                    "plan", "capture", "demo"):
        assert command in result.stdout


def test_bad_input_through_main_is_one_line_and_exit_2(tmp_path):
    result = _armcal("solve", str(tmp_path / "missing"))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().count("\n") == 0 and "session folder not found" in result.stderr


def test_check_on_the_builtin_sim_cell_through_main():
    result = _armcal("check")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "ready for capture" in result.stdout
    assert "[ WARN" not in result.stderr and "[ERROR" not in result.stderr


def test_validate_verdict_is_the_first_line_of_piped_output(rendered_session, held_out_session,
                                                             tmp_path):
    """Scripts read the verdict from the first line: no progress display may come before it."""
    calibration = tmp_path / "calibration.yaml"
    solved = _armcal("solve", str(rendered_session), "-o", str(calibration), "--bootstrap", "0",
                     "--folds", "0")
    assert solved.returncode == 0, solved.stdout + solved.stderr
    result = _armcal("validate", str(calibration), str(held_out_session))
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.splitlines()[0].startswith("PASS ")


BLAS_PROBE = ("import os, sys; import armcal.capture.cli.app; import numpy, scipy.linalg, cv2; "
              "numpy.ones((300, 300)) @ numpy.ones((300, 300)); "
              "print(os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))")


def test_commands_run_blas_on_one_thread_unless_the_user_says_otherwise():
    """The CLI sets OPENBLAS_NUM_THREADS=1 before numpy, scipy and OpenCV load their OpenBLAS
    copies: no BLAS thread pool starts (each spun a thread after every call); a value the user
    set is kept (then the pools start: more threads than the process's one)."""
    if not os.path.isdir("/proc/self/task"):
        pytest.skip("counts threads through /proc (Linux)")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    ours = subprocess.run([sys.executable, "-c", BLAS_PROBE], capture_output=True, text=True,
                          env=env, timeout=120, check=True)
    assert ours.stdout.split() == ["1", "1"]
    theirs = subprocess.run([sys.executable, "-c", BLAS_PROBE], capture_output=True, text=True,
                            env={**env, "OPENBLAS_NUM_THREADS": "2"}, timeout=120, check=True)
    value, threads = theirs.stdout.split()
    assert value == "2" and int(threads) > 1
