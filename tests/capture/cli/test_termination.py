"""SIGTERM (a kill, a supervisor stopping armcal) and SIGHUP (the terminal closed) during a
capture take the Ctrl-C path: the arm is stopped, the session is closed with an interrupted
record naming the signal, exit 130, and the session loads and resumes. Run as a user runs it:
``python -m armcal capture`` in a subprocess on the built-in simulated cell."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from armcal.capture.store.cell_config import builtin_config_path
from armcal.capture.store.session import load_session


def _records(session: Path) -> list[dict]:
    path = session / "records.jsonl"
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            pass  # a line being written
    return out


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_termination_signal_mid_capture_closes_the_session_resumable(sig, tmp_path):
    session = tmp_path / "session"
    proc = subprocess.Popen([sys.executable, "-m", "armcal", "capture", "--config",
                             str(builtin_config_path()), "--out", str(session), "--yes",
                             "--no-solve"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 120
        while sum(r.get("kind") == "frame" for r in _records(session)) < 2:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no frames stored in 120 s"
            time.sleep(0.05)
        sent = time.monotonic()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (out, err)
    assert took < 10, took  # the stop and the close are bounded
    assert "Traceback" not in err and "--resume" in err, err
    close = [r for r in _records(session) if r.get("kind") == "close"][-1]
    assert close["reason"] == f"interrupted by the user ({sig.name})", close
    loaded = load_session(session)  # valid: every stored frame is kept
    assert len(loaded.frames) >= 2
