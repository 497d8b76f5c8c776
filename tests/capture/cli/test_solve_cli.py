"""``armcal solve`` on rendered sessions with a known truth: accuracy, the 4.4 contract,
reproducibility, and degenerate data answered with exit 2."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from armcal.capture.cli.app import app
from armcal.core.transforms import rotation_angle_between

from ..conftest import render_session, true_poses

runner = CliRunner()


@pytest.fixture(scope="module")
def solved(rendered_session, tmp_path_factory):
    out = tmp_path_factory.mktemp("solved") / "calibration.yaml"
    result = runner.invoke(app, ["solve", str(rendered_session), "-o", str(out),
                                 "--bootstrap", "30", "--seed", "4"])
    assert result.exit_code == 0, result.output
    return out, result.output


def test_solution_matches_the_truth(solved, sim_scene):
    data = yaml.safe_load(solved[0].read_text())
    truth = sim_scene.truth
    T = np.asarray(data["T_base_camera"]["matrix"])
    # Corner noise ~0.02 px and robot noise 0.02 mm over 14 frames give a camera position
    # bound of a few tenths of a mm (the bootstrap std printed is ~0.1-0.3 mm); 1 mm is > 3 sigma.
    assert np.linalg.norm(T[:3, 3] - truth.hand_eye.T_mount_camera[:3, 3]) * 1000 < 1.0
    assert np.degrees(rotation_angle_between(T, truth.hand_eye.T_mount_camera)) < 0.1
    # the nominal square is 2.5 % off; the solve must find the true one to 0.1 %
    assert data["square_size"] == pytest.approx(truth.square_size, rel=1e-3)
    # the session's estimated intrinsics: the frames do not move them beyond their noise
    intr = next(d for d in data["prior_decisions"] if d["quantity"] == "intrinsics")
    assert intr["decision"] == "held" and "beyond their own noise" in intr["reason"]
    assert "held fixed" in data["intrinsics_source"]


def test_file_keeps_the_contract(solved):
    data = yaml.safe_load(solved[0].read_text())
    assert data["setup"] == "eye-to-hand"
    for name in ("T_base_camera", "T_tcp_board"):
        M = np.asarray(data[name]["matrix"])
        assert M.shape == (4, 4) and np.allclose(M[3], [0, 0, 0, 1])
        assert data[name]["ur_pose"].startswith("p[")
        assert len(data[name]["quaternion_xyzw"]) == 4
    unc = data["uncertainty"]["T_base_camera"]
    assert len(unc["translation_std_mm"]) == 3 and len(unc["rotation_std_deg"]) == 3
    assert all(v > 0 for v in unc["translation_std_mm"])
    assert data["uncertainty"]["method"] == "bootstrap"
    assert data["uncertainty_jacobian"]["method"] == "jacobian"
    assert data["residuals"]["rms_px"] < 0.5
    assert {"image_width", "camera_matrix", "distortion_coefficients"} <= set(data["intrinsics"])
    assert len(data["frames"]["used"]) == 14
    cv = data["cross_validation"]
    assert cv["held_out_rms_px"] >= cv["in_sample_rms_px"]
    assert data["inputs"]["session_content_hash"]
    assert "static_transform_publisher" not in data  # it lives under each transform
    assert data["T_base_camera"]["ros_static_transform_publisher"].endswith(
        "base camera_optical_frame")  # the child is the optical frame, named as such


def test_resolve_with_the_same_seed_is_identical(solved, rendered_session, tmp_path):
    again = tmp_path / "again.yaml"
    result = runner.invoke(app, ["solve", str(rendered_session), "-o", str(again),
                                 "--bootstrap", "30", "--seed", "4"])
    assert result.exit_code == 0, result.output
    assert again.read_bytes() == solved[0].read_bytes()


def test_robot_pose_model_is_chosen_recorded_and_can_be_kept(solved, rendered_session,
                                                              tmp_path):
    data = yaml.safe_load(solved[0].read_text())
    model = data["solver"]["robot_pose_model"]
    assert model["chosen"] in ("pose corrections", "poses as reported")
    # the chosen model's held-out RMS is the file's cross-validation
    key = "held_out_corrections_px" if model["chosen"] == "pose corrections" \
        else "held_out_reported_px"
    assert model[key] == pytest.approx(data["cross_validation"]["held_out_rms_px"], abs=1e-3)
    assert f"robot pose model: {model['chosen']}, chosen by cross-validation" in solved[1]
    kept = tmp_path / "kept.yaml"
    result = runner.invoke(app, ["solve", str(rendered_session), "-o", str(kept),
                                 "--bootstrap", "0", "--pose-model", "corrections"])
    assert result.exit_code == 0, result.output
    data = yaml.safe_load(kept.read_text())
    assert "robot_pose_model" not in data["solver"] and data["solver"]["cost"] == "robust"
    bad = runner.invoke(app, ["solve", str(rendered_session), "-o", str(kept),
                              "--pose-model", "exact"])
    assert bad.exit_code == 2
    assert "pose model 'exact': expected one of auto, corrections" in bad.output


def test_summary_names_the_square_size_and_error_bars(solved):
    output = solved[1]
    assert "square size: 25.6" in output and "nominal 25.0000 mm" in output
    assert "+- 1 std" in output and "(bootstrap)" in output


def test_bad_pose_is_rejected_and_named_and_moves_no_intrinsics(rendered_session, tmp_path):
    """A frame paired with a pose 20 mm off, intrinsics estimated and freed jointly (default):
    the frame is rejected with the reason and the camera model is not dragged away by it."""
    import shutil

    from armcal.capture.store.session import SessionWriter

    copy = tmp_path / "s"
    shutil.copytree(rendered_session, copy, ignore=shutil.ignore_patterns("cache"))
    writer = SessionWriter.resume(copy)
    frame = writer.frames[1]
    T = frame.T_base_tcp.copy()
    T[0, 3] += 0.02
    writer.add_frame((copy / frame.image).read_bytes(), T)
    out = tmp_path / "cal.yaml"
    result = runner.invoke(app, ["solve", str(copy), "-o", str(out), "--bootstrap", "0",
                                 "--folds", "0"])
    assert result.exit_code == 0, result.output
    data = yaml.safe_load(out.read_text())
    assert [r["frame"] for r in data["frames"]["rejected"]] == ["f0015"]
    reason = data["frames"]["rejected"][0]["reason"]
    assert 19.0 < float(reason.split("reported tool pose is ")[1].split(" mm")[0]) < 21.0
    # the bad frame moves no intrinsics: the estimated ones are not moved beyond their noise
    intr = next(d for d in data["prior_decisions"] if d["quantity"] == "intrinsics")
    assert intr["decision"] == "held", intr["reason"]
    assert data["residuals"]["rms_px"] < 0.1


def _poses_about_one_axis(sim_scene, n: int) -> list[np.ndarray]:
    from armcal.core.transforms import T_from_rotvec

    start = sim_scene.cfg.robot.start_pose
    return [start @ T_from_rotvec([0, 0, np.radians(6 * k)], [0, 0, 0]) for k in range(n)]


def test_rotation_about_one_axis_is_reported(sim_scene, tmp_path):
    session = render_session(sim_scene, tmp_path / "s", _poses_about_one_axis(sim_scene, 5),
                             intrinsics=sim_scene.truth.intrinsics)
    result = runner.invoke(app, ["solve", str(session), "--bootstrap", "0", "--folds", "0"])
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    assert "axis" in result.output.lower()


def test_too_few_frames_is_reported(sim_scene, tmp_path):
    session = render_session(sim_scene, tmp_path / "s", true_poses(sim_scene, 2, seed=1),
                             intrinsics=sim_scene.truth.intrinsics)
    result = runner.invoke(app, ["solve", str(session), "--bootstrap", "0", "--folds", "0"])
    assert result.exit_code == 2, result.output
    assert "frames" in result.output and "Traceback" not in result.output


def test_board_never_seen_is_reported(tmp_path):
    from armcal.capture.store.session import SessionHeader, SessionWriter
    from armcal.solver.board import BoardSpec

    writer = SessionWriter.create(tmp_path / "s", SessionHeader(
        setup="eye-to-hand", board=BoardSpec("checkerboard", (9, 6), 0.025)))
    for k in range(3):
        writer.add_frame(np.full((120, 160), 90 + k, np.uint8), np.eye(4))
    result = runner.invoke(app, ["solve", str(tmp_path / "s")])
    assert result.exit_code == 2, result.output
    assert "board was not found in any of the 3 frames" in result.output


def test_missing_session_is_one_line(tmp_path):
    result = runner.invoke(app, ["solve", str(tmp_path / "nope")])
    assert result.exit_code == 2
    assert result.output.strip().count("\n") == 0 and "session folder not found" in result.output


def test_a_pulled_square_is_held_written_and_exits_3(rendered_session, tmp_path):
    """The rendered board is 2.5 % larger than its nominal size; with a 0.2 % tolerance that is a
    pull of about 12 prior sigmas: the file holds the nominal size, names the other answer and
    the camera shift between them, the verdict needs attention, exit 3 (docs/design.md)."""
    out = tmp_path / "cal.yaml"
    result = runner.invoke(app, ["solve", str(rendered_session), "-o", str(out),
                                 "--bootstrap", "0", "--square-tolerance", "0.002"])
    assert result.exit_code == 3, result.output
    assert "needs attention:" in result.output and str(out) in result.output
    data = yaml.safe_load(out.read_text())
    assert data["verdict"]["status"] == "needs attention"
    square = next(d for d in data["prior_decisions"] if d["quantity"] == "square size")
    assert square["decision"] == "held" and square["pull_sigmas"] > 3
    assert square["camera_shift_mm"] > 1 and "refined, it would move the camera" in \
        square["reason"]
    assert data["square_size"] == pytest.approx(0.025) and data["square_size_fixed"] is True


def test_the_default_solve_says_what_it_held_and_why(solved):
    data = yaml.safe_load(solved[0].read_text())
    assert data["verdict"]["status"] == "ok" and data["verdict"]["reasons"] == []
    # the 2.5 % board moves the camera far beyond its sigma from the nominal-size answer: the
    # verdict says so (a note: the frames determine it)
    note = data["verdict"]["notes"][0]
    assert note.startswith("square size refined: the camera is") and "printed scale" in note
    quantities = {d["quantity"]: d for d in data["prior_decisions"]}
    assert set(quantities) == {"square size", "intrinsics"}
    for d in quantities.values():
        assert d["decision"] in ("held", "refined") and d["reason"]
        assert f"{d['quantity']}: {d['decision']} (" in solved[1]
    # the rendered board is 2.5 % large and the frames pin it: refined
    assert quantities["square size"]["decision"] == "refined"


def test_intrinsics_that_did_not_converge_stop_the_solve(rendered_session, tmp_path, monkeypatch):
    """A session-intrinsics estimate that did not converge is never solved from: exit 2 naming
    it (its own warning) and the remedy; no file is written."""
    import dataclasses

    from armcal.capture.workflows import problem as problem_workflow

    real = problem_workflow.estimate_intrinsics

    def unconverged(*args, **kwargs):
        est = real(*args, **kwargs)
        return dataclasses.replace(est, converged=False, warnings=est.warnings + (
            "the fit did not converge: after 3000 Levenberg-Marquardt iterations ...",))

    monkeypatch.setattr(problem_workflow, "estimate_intrinsics", unconverged)
    out = tmp_path / "cal.yaml"
    result = runner.invoke(app, ["solve", str(rendered_session), "-o", str(out),
                                 "--bootstrap", "0"])
    assert result.exit_code == 2, result.output
    assert "did not converge" in result.output and "--intrinsics" in result.output
    assert not out.exists()
