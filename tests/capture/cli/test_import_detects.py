"""``armcal import`` decodes every image once and detects the board in it then (in worker
processes): the session's detection cache is full after the import, holds what a fresh
detection finds, and the solve and ``detect`` that follow decode nothing again."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

import armcal.capture.workflows.detection as detection_module
from armcal.capture.store.session import load_session
from armcal.capture.workflows.detection import detect_session
from armcal.capture.workflows.importing import import_images
from armcal.solver.detection.cascade import detect_board

from .integrity_helpers import export_session, import_into, run


def test_import_caches_what_a_fresh_detection_finds(rendered_session, tmp_path, monkeypatch):
    exported = export_session(rendered_session, tmp_path / "x")
    code, output = import_into(exported, tmp_path / "s")
    assert code == 0, output
    assert "board found in 14 of 14 frames" in output
    session = load_session(tmp_path / "s")
    entries = list((session.cache_dir / "detections").glob("*.json"))
    assert len(entries) == 14
    # the cache serves every frame: detecting again must not open a single image
    def no_detection(*_args, **_kwargs):
        raise AssertionError("a frame was detected again after the import")

    monkeypatch.setattr(detection_module, "_detect_file", no_detection)
    cached = detect_session(session, workers=1)
    for frame in session.frames[::5]:
        fresh = detect_board(session.read_image(frame), session.header.board)
        assert fresh.found and cached[frame.id].found
        assert np.array_equal(cached[frame.id].ids, fresh.ids)
        assert np.abs(cached[frame.id].corners_px - fresh.corners_px).max() < 1e-9
    # the fingerprints for the solve's provenance came from the same decode
    prints = json.loads((session.cache_dir / "fingerprints.json").read_text())
    assert {f.image_sha256 for f in session.frames} <= set(prints)
    code, output = run("solve", tmp_path / "s", "--bootstrap", "0", "--folds", "0")
    assert code == 0, output


def test_parallel_import_stores_the_same_session_as_one_process(rendered_session, tmp_path):
    exported = export_session(rendered_session, tmp_path / "x")
    one = import_images(exported / "images", exported / "poses.csv", exported / "board.yaml",
                        tmp_path / "one", workers=1)
    two = import_images(exported / "images", exported / "poses.csv", exported / "board.yaml",
                        tmp_path / "two", workers=2)
    a, b = load_session(tmp_path / "one"), load_session(tmp_path / "two")
    assert [f.image_sha256 for f in a.frames] == [f.image_sha256 for f in b.frames]
    assert all(np.array_equal(f.T_base_tcp, g.T_base_tcp) for f, g in zip(a.frames, b.frames,
                                                                        strict=True))
    assert one.inspections == two.inspections
    assert [d for _, d in one.inspections if not d["found"]] == []


def test_a_frame_without_the_board_is_named_at_import(rendered_session, tmp_path):
    exported = export_session(rendered_session, tmp_path / "x")
    image = cv2.imread(str(exported / "images" / "0003.png"), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(exported / "images" / "0003.png"), cv2.GaussianBlur(image, (0, 0), 25))
    code, output = import_into(exported, tmp_path / "s")
    assert code == 0, output
    assert "board found in 13 of 14 frames" in output
    warning = next(line for line in output.splitlines() if "no board detected" in line)
    assert "1 frame(s): f0004;" in warning and "armcal detect" in warning


def test_the_import_command_loads_no_scipy(rendered_session, tmp_path):
    """Importing and detecting needs numpy and OpenCV only; scipy costs ~0.3 s of start-up
    (docs/design.md, start-up cost)."""
    import subprocess
    import sys

    exported = export_session(rendered_session, tmp_path / "x")
    code = ("import sys\nfrom armcal.capture.cli.app import main\n"
            "sys.argv = ['armcal', 'import', *sys.argv[1:]]\n"
            "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
            "print('scipy loaded:', sorted(m for m in sys.modules if m.startswith('scipy'))[:3])")
    out = subprocess.run([sys.executable, "-c", code, str(exported / "images"), "--poses",
                          str(exported / "poses.csv"), "--board", str(exported / "board.yaml"),
                          "--out", str(tmp_path / "s")], capture_output=True, text=True,
                         timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    assert "board found in 14 of 14 frames" in out.stdout
    assert "scipy loaded: []" in out.stdout


def test_ctrl_c_during_a_parallel_import_leaves_nothing_behind(rendered_session, tmp_path):
    """SIGINT to the whole process group (what a terminal's Ctrl-C sends: the workers get it
    too) while frames are being stored: exit 130, one line, no traceback, no session, no
    staging folder and no worker left running."""
    import os
    import signal
    import subprocess
    import sys
    import time

    exported = export_session(rendered_session, tmp_path / "x")
    names = sorted((exported / "images").glob("*.png"))
    rows = (exported / "poses.csv").read_text().splitlines()
    for copy in range(1, 8):                      # 112 distinct pictures: a longer import
        for k, name in enumerate(names):
            image = cv2.imread(str(name), cv2.IMREAD_GRAYSCALE)
            image[0, copy] ^= 1
            cv2.imwrite(str(name.with_name(f"c{copy}_{name.name}")), image)
            rows.append(f"c{copy}_{name.name}," + rows[k + 1].split(",", 1)[1])
    (exported / "poses.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "armcal", "import", str(exported / "images"),
                             "--poses", str(exported / "poses.csv"), "--board",
                             str(exported / "board.yaml"), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list(tmp_path.glob(".s.importing-*/session/frames/*.png"))) >= 5:
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the import ended before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)
    output, _ = proc.communicate(timeout=30)
    assert proc.returncode == 130, output
    assert "Traceback" not in output and "interrupted" in output
    assert not out.exists() and not list(tmp_path.glob(".s.importing-*"))
    time.sleep(0.5)
    with pytest.raises(ProcessLookupError):      # the group is gone: workers included
        os.killpg(proc.pid, 0)


def test_import_in_one_process_on_request(rendered_session, tmp_path, monkeypatch):
    """``--workers 1``: no worker pool is started, and the same detections are cached."""
    import armcal.capture.store.importer as importer_module

    def no_pool(*_args, **_kwargs):
        raise AssertionError("a worker pool was started for --workers 1")

    monkeypatch.setattr(importer_module, "ProcessPoolExecutor", no_pool)
    exported = export_session(rendered_session, tmp_path / "x")
    code, output = run("import", exported / "images", "--poses", exported / "poses.csv",
                       "--board", exported / "board.yaml", "--out", tmp_path / "s",
                       "--workers", "1")
    assert code == 0, output
    assert "board found in 14 of 14 frames" in output
    assert len(list((tmp_path / "s" / "cache" / "detections").glob("*.json"))) == 14


def _die(job):
    """A worker that dies as a killed one does (SIGKILL, the OOM killer)."""
    import os

    os._exit(9)


def test_a_worker_that_dies_fails_the_import_in_one_line(rendered_session, tmp_path,
                                                          monkeypatch):
    import armcal.capture.store.importer as importer_module

    monkeypatch.setattr(importer_module, "_load_frame", _die)
    exported = export_session(rendered_session, tmp_path / "x")
    code, output = import_into(exported, tmp_path / "s")
    assert code == 1, output
    assert "a worker process died" in output and "Traceback" not in output
    assert not (tmp_path / "s").exists() and not list(tmp_path.glob(".s.importing-*"))
