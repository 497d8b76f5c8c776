"""The report's verdict banner (READY / NOT READY / NOT VALIDATED) with its reasons, the warning
styles, original image names beside frame ids, RPY and ROS frame names, readable sketch labels;
the banner's colours checked in a real headless browser."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from armcal.capture.cli.app import app
from armcal.core.transforms import T_from_rotvec

runner = CliRunner()
CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="module")
def solved(rendered_session, held_out_session, tmp_path_factory):
    """The rendered frames as if imported (their records name im_<k>.png) plus one frame whose pose
    is 20 mm off (rejected), solved; a validation session beside it."""
    from armcal.capture.store.session import SessionWriter, load_session

    root = tmp_path_factory.mktemp("verdict")
    old = load_session(rendered_session)
    writer = SessionWriter.create(root / "session", old.header, old.intrinsics)
    for f in old.frames:
        writer.add_frame((rendered_session / f.image).read_bytes(), f.T_base_tcp,
                         source=f"poses.csv line {f.index + 1}", image_name=f"im_{f.index}.png")
    bad = old.frames[2]
    writer.add_frame((rendered_session / bad.image).read_bytes(),
                     bad.T_base_tcp @ T_from_rotvec([0, 0, 0], [0.02, 0, 0]),
                     source="poses.csv line 99", image_name="wrong_pose.png")
    shutil.copytree(held_out_session, root / "validation")
    result = runner.invoke(app, ["solve", str(root / "session"), "--bootstrap", "0", "--folds",
                                 "3", "--fix-intrinsics", "--link-to-optical", "rep103"])
    assert result.exit_code == 0, result.output
    return root / "session"


def _report(session, tmp_path, name, **kwargs):
    from armcal.capture.report.folder import write_report
    from armcal.capture.workflows.report_data import gather

    index = write_report(gather(session, **kwargs), tmp_path / name)
    return index, index.read_text(encoding="utf-8")


def _banner(page: str) -> str:
    return re.search(r"<div class='banner (\w+)' id='verdict'.*?</div></div>", page, re.S)


def test_ready_banner_first_with_its_reasons(solved, tmp_path):
    _, page = _report(solved, tmp_path, "ready")
    body = page.split("<body>")[1]
    m = _banner(body)
    assert m is not None and m.group(1) == "ready"
    assert body.index("id='verdict'") < body.index("class='cards'")  # above the tiles
    banner = m.group(0)
    assert ">READY<" in banner and "validation PASSED on 6 fresh frames" in banner
    # what to read anyway: the rejected frame under its original image name
    assert "Read before deploying" in banner
    assert re.search(r"frame f0015 \(wrong_pose\.png\) rejected: .*pose disagreement", banner)


def test_not_ready_when_validation_fails(solved, tmp_path):
    _, page = _report(solved, tmp_path, "strict",
                      thresholds={"rms_mm": 1.0, "p95_mm": 2.0, "rms_px": 1e-6})
    m = _banner(page)
    assert m.group(1) == "notready" and ">NOT READY<" in m.group(0)
    assert "validation FAILED on 6 fresh frames: rms_px" in m.group(0)


def test_a_calibration_that_needs_attention_is_not_ready(solved, tmp_path):
    """A square pulled beyond 3 prior sigmas (a 0.2 % tolerance against the 2.5 % large
    rendered board): exit 3 from solve, and the report says NOT READY with the reason, even
    with validation passing."""
    copy = tmp_path / "pulled" / "session"
    shutil.copytree(solved, copy)
    shutil.copytree(solved.parent / "validation", copy.parent / "validation")
    result = runner.invoke(app, ["solve", str(copy), "--bootstrap", "0", "--folds", "3",
                                 "--fix-intrinsics", "--square-tolerance", "0.002"])
    assert result.exit_code == 3, result.output
    _, page = _report(copy, tmp_path, "pulled")
    m = _banner(page)
    assert m.group(1) == "notready" and ">NOT READY<" in m.group(0)
    assert "the solve needs attention: square size:" in m.group(0)


def test_not_validated_without_fresh_poses(solved, tmp_path):
    lonely = tmp_path / "alone" / "session"
    shutil.copytree(solved, lonely)
    _, page = _report(lonely, tmp_path, "alone")
    m = _banner(page)
    assert m.group(1) == "notvalidated" and ">NOT VALIDATED<" in m.group(0)
    assert "no session of fresh poses was validated on" in m.group(0)


def test_warning_styles_names_and_ros_frames(solved, tmp_path):
    import yaml

    _, page = _report(solved, tmp_path, "styles")
    table = re.search(r"<table class='frames'>(.*?)</table>", page, re.S).group(1)
    rows = re.findall(r"<tr(?: class='(\w+)')?>(.*?)</tr>", table, re.S)[1:]
    by_id = {re.search(r">(f\d+)</a>", r).group(1): (cls, r) for cls, r in rows}
    assert by_id["f0015"][0] == "warnrow" and ">rejected</span>" in by_id["f0015"][1]
    assert all(cls == "" for fid, (cls, _) in by_id.items() if fid != "f0015")
    for k in range(1, 15):  # original image names beside frame ids, in table and captions
        assert f"<td class='l'>im_{k}.png</td>" in by_id[f"f{k:04d}"][1]
        assert f"f{k:04d} im_{k}.png (used)" in page
    cal = yaml.safe_load((solved / "calibration.yaml").read_text())
    cv = cal["cross_validation"]
    ratio = cv["held_out_rms_px"] / cv["in_sample_rms_px"]
    styled = f"<span class='warntext'>{ratio:.2f} (&ge; 2)</span>" in page
    assert styled == (ratio >= 2.0)
    for fid, (_, row) in by_id.items():  # per-frame held-out cells: styled exactly at >= 2x
        held = cal["cross_validation"]["per_frame_held_out_rms_px"].get(fid)
        fit = cal["residuals"]["per_frame_rms_px"].get(fid)
        if held is not None and fit:
            assert (f"<span class='warntext'>{held:.4f}</span>" in row) == (held >= 2 * fit)
    for message in cal["warnings"]:
        assert message.replace("'", "&#x27;") in page or message in page
    # RPY beside the rotation vector, and the transforms under the ROS frame names
    rpy = np.degrees(cal["T_base_camera"]["rpy_rad"])
    assert all(f"<td>{v:.4f}</td>" in page for v in rpy)
    assert "base → camera_optical_frame" in page
    assert "<code>camera_link</code>" in page and "T_base_camera_link" in page


def test_sketch_labels_keep_clear_of_each_other_and_the_axes():
    from armcal.capture.report.poses import _box_distance, _segment_points, label_boxes

    # tcp and board at one point (board on the tool), the base axes right beside them
    origin = (200, 200)
    segments = [((200, 200), (260, 200)), ((200, 200), (200, 140)), ((200, 200), (160, 240)),
                ((190, 205), (250, 205)), ((40, 300), (200, 200))]
    labels = [("base", (205, 210)), ("camera", (60, 300)), ("tcp", origin), ("board", origin)]
    placed = label_boxes((440, 570), labels, segments)
    boxes = [b for _, _, b in placed]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert a[2] < b[0] or b[2] < a[0] or a[3] < b[1] or b[3] < a[1], (a, b)
    points = _segment_points(segments)
    for name, _, box in placed:
        assert _box_distance(points, box).min() >= 3.0, name


def _chromium(args, tmp_path):
    return subprocess.run(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", *args],
        capture_output=True, text=True, timeout=60, check=False)


@pytest.mark.parametrize("state, thresholds, colour", [
    ("ready", None, (0xe6, 0xf4, 0xe3)),               # BGR of #e3f4e6
    ("notready", {"rms_px": 1e-6}, (0xe5, 0xe7, 0xfd)),  # BGR of #fde7e5
])
def test_the_browser_shows_the_banner_in_its_colour(solved, tmp_path, state, thresholds,
                                                     colour):
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium not installed; .ci/run installs it")
    index, _ = _report(solved, tmp_path, state, thresholds=thresholds)
    shot = tmp_path / f"{state}.png"
    run = _chromium([f"--screenshot={shot}", "--window-size=1280,900", index.as_uri()],
                    tmp_path)
    assert run.returncode == 0 and shot.is_file(), run.stderr[-2000:]
    top = cv2.imread(str(shot), cv2.IMREAD_COLOR)[:450]
    near = np.all(np.abs(top.astype(int) - np.array(colour)) <= 3, axis=2)
    assert near.mean() > 0.15, f"{state}: {near.mean():.3f} of the top in the banner colour"
    other = (0xe5, 0xe7, 0xfd) if state == "ready" else (0xe6, 0xf4, 0xe3)
    assert np.all(np.abs(top.astype(int) - np.array(other)) <= 3, axis=2).mean() < 0.01
