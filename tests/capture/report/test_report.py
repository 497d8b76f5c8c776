"""``armcal report``: a self-contained folder whose every link resolves, whose figures are real
pictures, whose numbers are the calibration file's, and which a real browser renders offline."""

from __future__ import annotations

import html
import re
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from armcal.capture.cli.app import app
from armcal.core.transforms import T_from_rotvec

runner = CliRunner()
CHROMIUM = Path("/usr/bin/chromium")
LINK = re.compile(r"""\b(?:src|href)\s*=\s*(['"])(.*?)\1""", re.IGNORECASE)


@pytest.fixture(scope="module")
def cell(rendered_session, held_out_session, tmp_path_factory):
    """A solved copy of the rendered session, plus a blank frame (not detected) and a frame
    whose pose is 20 mm off (rejected), with a ``validation`` session beside it; the report is
    written by the CLI with no options (so the validation session is found)."""
    from armcal.capture.store.session import SessionWriter, load_session

    root = tmp_path_factory.mktemp("report")
    session = root / "session"
    shutil.copytree(rendered_session, session)
    shutil.copytree(held_out_session, root / "validation")
    stored = load_session(session)
    writer = SessionWriter.resume(session)
    image = stored.read_image(stored.frames[1])
    writer.add_frame(np.full_like(image, 90), stored.frames[0].T_base_tcp, source="blank")
    moved = image.copy()
    moved[0, 0] ^= 1  # another shot of that view (the same bytes would be a repeated frame)
    writer.add_frame(moved, stored.frames[1].T_base_tcp @ T_from_rotvec([0, 0, 0], [0.02, 0, 0]),
                     source="wrong pose")
    # intrinsics estimated, then held fixed (joint refinement is not what this test is about)
    result = runner.invoke(app, ["solve", str(session), "--bootstrap", "10", "--folds", "3",
                                 "--fix-intrinsics"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["report", str(session)])
    assert result.exit_code == 0, result.output
    index = session / "report" / "index.html"
    assert str(index) in result.output.replace("\n", "")
    calibration = yaml.safe_load((session / "calibration.yaml").read_text())
    return session, index, index.read_text(encoding="utf-8"), calibration


def _links(page: str) -> list[str]:
    return [m.group(2) for m in LINK.finditer(page)]


def test_every_link_is_a_file_in_the_report_folder(cell):
    _, index, page, _ = cell
    links = _links(page)
    assert len(links) > 20
    ids = set(re.findall(r"\bid='([^']+)'", page))
    for link in links:
        assert "://" not in link and not link.startswith("//"), f"external resource {link}"
        if link.startswith("#"):
            assert link[1:] in ids, f"anchor {link} has no target"
            continue
        target = (index.parent / link).resolve()
        assert target.is_file(), f"{link} does not exist"
        assert index.parent.resolve() in target.parents, f"{link} leaves the report folder"
    assert "<link" not in page.lower() and "<script src" not in page.lower()
    assert "@import" not in page and "url(" not in page


def test_every_png_decodes_and_is_a_picture(cell):
    _, index, page, _ = cell
    pngs = sorted(index.parent.glob("*.png"))
    referenced = {link for link in _links(page) if link.endswith(".png")}
    assert {p.name for p in pngs} == referenced  # every picture is shown, none is missing
    for path in pngs:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        assert image is not None, f"{path.name} does not decode"
        assert image.shape[0] >= 200 and image.shape[1] >= 300, path.name
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        assert grey.std() > 12, f"{path.name} is blank (std {grey.std():.1f})"
        assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20, f"{path.name} is flat"


def test_the_frames_table_lists_every_frame(cell):
    session, _, page, calibration = cell
    from armcal.capture.store.session import load_session

    frames = [f.id for f in load_session(session).frames]
    table = re.search(r"<table class='frames'>(.*?)</table>", page, re.S).group(1)
    rows = re.findall(r"<tr(?: class='\w+')?>(.*?)</tr>", table, re.S)[1:]
    assert [re.search(r">(f\d+)</a>", r).group(1) for r in rows] == frames
    listed = calibration["frames"]
    status = {fid: "used" for fid in listed["used"]}
    status.update({r["frame"]: "rejected" for r in listed["rejected"]})
    status.update({r["frame"]: "not detected" for r in listed["not_detected"]})
    assert sorted(status) == frames and sorted(set(status.values())) == [
        "not detected", "rejected", "used"]
    reasons = {r["frame"]: r["reason"] for r in listed["rejected"] + listed["not_detected"]}
    for row, fid in zip(rows, frames):
        assert f">{status[fid]}</span>" in row
        if fid in reasons:
            assert html.escape(reasons[fid]) in row
        rms = calibration["residuals"]["per_frame_rms_px"].get(fid)
        if rms is not None:
            assert f"<td>{rms:.4f}</td>" in row
    for fid in frames:  # and each frame has its overlay
        assert f"id='overlay-{fid}'" in page and f"overlay_{fid}.png" in page


def test_values_are_the_calibration_files(cell):
    _, _, page, cal = cell
    assert f"{cal['square_size'] * 1000:.4f} mm" in page
    assert f"{cal['inputs']['nominal_square_size_mm']:.4f}" in page
    T = np.asarray(cal["T_base_camera"]["matrix"])
    for v in T[:3, 3] * 1000:
        assert f"<td>{v:.3f}</td>" in page
    for method in ("uncertainty", "uncertainty_jacobian"):
        for v in cal[method]["T_base_camera"]["translation_std_mm"]:
            assert f"<td>{v:.3f}</td>" in page
        assert f"<td>{cal[method]['square_size_std_mm']:.5f}</td>" in page
    cv = cal["cross_validation"]
    assert f"{cv['held_out_rms_px']:.4f}" in page and f"{cv['in_sample_rms_px']:.4f}" in page
    assert f"{cal['residuals']['rms_px']:.4f} px" in page
    assert cal["T_base_camera"]["ur_pose"] in page
    assert html.escape(cal["intrinsics_source"]) in page and "held fixed" in page
    assert "data-images-loaded" not in page.split("<body")[1].split(">")[0]  # set by the script


def test_recomputed_residuals_reproduce_the_files(cell):
    """The solve-side predictions (reported pose plus the solve's correction) give the file's
    per-frame RMS; the reported-pose predictions are no better than that."""
    from armcal.capture.workflows.report_data import gather

    session, _, _, cal = cell
    data = gather(session)
    used = [f for f in data.frames if f.status == "used"]
    assert len(used) == len(cal["frames"]["used"])
    for f in used:
        assert f.rms_solve_px == pytest.approx(cal["residuals"]["per_frame_rms_px"][f.frame_id],
                                               rel=0.02, abs=2e-4), f.frame_id
        assert f.rms_reported_px >= f.rms_solve_px * 0.8
        assert len(f.predicted_px) == len(f.detected_px)


def test_validation_section_matches_armcal_validate(cell, held_out_session):
    session, _, page, _ = cell
    result = runner.invoke(app, ["validate", str(session / "calibration.yaml"),
                                 str(session.parent / "validation")])
    assert result.exit_code in (0, 1), result.output
    rms_mm = re.search(r"RMS (\d+\.\d+) mm at the board", result.output).group(1)
    section = page.split("<h2>Validation on fresh poses</h2>")[1].split("<h2>")[0]
    verdict = "PASS" if result.exit_code == 0 else "FAIL"
    assert f">{verdict}</span>" in section
    value = float(re.search(r"<td class='l'>rms_mm</td><td>(\d+\.\d+)</td>", section).group(1))
    assert f"{value:.3f}" == rms_mm
    for k in range(1, 7):
        assert f"validation_f{k:04d}.png" in section


def test_explicit_validation_and_out_folder(cell, held_out_session, tmp_path):
    session = cell[0]
    out = tmp_path / "elsewhere"
    result = runner.invoke(app, ["report", str(session), "--validation", str(held_out_session),
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    page = (out / "index.html").read_text(encoding="utf-8")
    assert str(held_out_session) in page and (out / "validation_bars.png").is_file()


def test_text_from_the_session_is_escaped(cell, tmp_path):
    from armcal.capture.report.folder import write_report
    from armcal.capture.workflows.report_data import gather

    odd = tmp_path / "cell <b>&'\"x"
    shutil.copytree(cell[0], odd, ignore=shutil.ignore_patterns("report"))
    page = write_report(gather(odd), tmp_path / "r").read_text(encoding="utf-8")
    assert "<b>&'" not in page
    assert "cell &lt;b&gt;&amp;&#x27;&quot;x" in page
    assert "No validation session" in page  # none inside or beside this copy


def _one_line_error(result, *needles):
    assert result.exit_code == 2, result.output
    assert result.output.strip().count("\n") == 0, result.output
    assert "Traceback" not in result.output
    for needle in needles:
        assert needle in result.output


def test_missing_calibration_says_to_solve_first(rendered_session, tmp_path):
    session = tmp_path / "s"
    shutil.copytree(rendered_session, session, ignore=shutil.ignore_patterns("calibration.yaml"))
    result = runner.invoke(app, ["report", str(session)])
    _one_line_error(result, "calibration.yaml", "armcal solve")


def test_bad_inputs_exit_2_with_one_line(cell, tmp_path):
    session = cell[0]
    _one_line_error(runner.invoke(app, ["report", str(tmp_path / "nope")]),
                    "session folder not found")
    _one_line_error(runner.invoke(app, ["report", str(session), "--calibration",
                                        str(tmp_path / "none.yaml")]), "none.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("setup: [unclosed\n")
    _one_line_error(runner.invoke(app, ["report", str(session), "--calibration", str(broken)]),
                    "broken.yaml")
    _one_line_error(runner.invoke(app, ["report", str(session), "--validation",
                                        str(tmp_path / "gone")]), "gone")
    # the solved session itself has no frame the solve did not see
    _one_line_error(runner.invoke(app, ["report", str(session), "--validation", str(session),
                                        "--out", str(tmp_path / "r")]),
                    "no frame the solve did not use")


def test_figure_helpers():
    from armcal.capture.report.figures import coverage_map, magnification, nice_ticks

    ticks, decimals = nice_ticks(-0.047, 0.052)
    assert ticks[0] >= -0.047 - 1e-12 and ticks[-1] <= 0.052 + 1e-12 and len(ticks) >= 4
    assert decimals == 2
    assert magnification(np.array([[0.03, 0.04]]), 12.0) == 200  # 0.05 px -> 10 px, 1-2-5
    # 80 x 120 image, 40 px cells: 2 x 3 cells, corners in 2 of them
    _, covered = coverage_map((80, 120), [np.array([[5.0, 5.0], [10, 12], [60, 100]])])
    assert covered == pytest.approx(2 / 6)


def _chromium(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
         "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}",
         "--virtual-time-budget=5000", *args],
        capture_output=True, text=True, timeout=60, check=False)


def test_a_headless_browser_loads_every_image(cell, tmp_path):
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium not installed; .ci/run installs it")
    _, index, page, _ = cell
    n_images = page.count("<img ")
    dom = _chromium(["--dump-dom", index.as_uri()], tmp_path)
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert f'data-images-loaded="{n_images}/{n_images}"' in dom.stdout, (
        re.findall(r'data-images-loaded="[^"]*"', dom.stdout), dom.stderr[-2000:])
    shot = tmp_path / "shot.png"
    run = _chromium([f"--screenshot={shot}", "--window-size=1280,2000", index.as_uri()],
                    tmp_path)
    assert run.returncode == 0 and shot.is_file(), run.stderr[-2000:]
    image = cv2.imread(str(shot), cv2.IMREAD_COLOR)
    assert image is not None and image.shape[:2] == (2000, 1280)
    assert cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).std() > 15  # text, tables and figures


def test_thresholds_come_from_the_cell_config(cell, held_out_session, tmp_path):
    """With --config, the cell's validation thresholds decide the report's verdict."""
    import yaml

    from armcal.capture.store.cell_config import builtin_config_path

    data = yaml.safe_load(builtin_config_path().read_text())
    data["validation"] = {"rms_px": 1e-6}  # nothing can pass this (the board is inline)
    strict = tmp_path / "strict_cell.yaml"
    strict.write_text(yaml.safe_dump(data))
    out = tmp_path / "strict_report"
    result = runner.invoke(app, ["report", str(cell[0]), "--validation", str(held_out_session),
                                 "--out", str(out), "--config", str(strict)])
    assert result.exit_code == 0, result.output
    section = (out / "index.html").read_text(encoding="utf-8").split(
        "<h2>Validation on fresh poses</h2>")[1].split("<h2>")[0]
    assert ">FAIL</span>" in section and "rms_px" in section
