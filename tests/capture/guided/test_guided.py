"""The guided session on the simulated cell: explore, plan, adaptive stop at the target, resume."""

from __future__ import annotations

import os
import signal
import threading

import numpy as np
import pytest

from armcal.capture.guided.adaptive import StopTarget
from armcal.capture.guided.engine import PlanDeclined
from armcal.capture.guided.session import GuidedSession, GuidedSettings, load_plan
from armcal.capture.store.session import SessionHeader, SessionWriter, load_session
from armcal.core.transforms import rotation_angle_between
from armcal.drivers.sim.cell import build_sim_cell

from ..conftest import sim_cell_settings
from .test_engine import SETTINGS, ScriptedUI


def _devices(sim_scene, seed=2, **arm_overrides):
    arm, camera = build_sim_cell(sim_cell_settings(sim_scene.cfg, arm_overrides), rng_seed=seed)
    arm.connect()
    camera.open()
    return arm, camera


def _session(sim_scene, path, arm, camera, target, resume=False):
    writer = SessionWriter.resume(path) if resume else SessionWriter.create(
        path, SessionHeader(setup="eye-to-hand", board=sim_scene.cfg.board))
    settings = GuidedSettings(target=target, capture=SETTINGS)
    return GuidedSession(arm, camera, writer, ScriptedUI(), "eye-to-hand", sim_scene.cfg.board,
                         None, (1280, 720), settings)


def _always_yes(plan, phase):
    return True


def test_adaptive_stop_meets_its_target(sim_scene, tmp_path):
    """On an arm with exact kinematics (the simulated cell's kinematic error switched off), the
    std shrinks to a tight target and the quick solve's error is within it."""
    arm, camera = _devices(sim_scene, kinematic_error_mm=0.0)
    target = StopTarget(translation_mm=0.12, rotation_deg=0.012, min_frames=8, max_frames=25)
    session = _session(sim_scene, tmp_path / "s", arm, camera, target)
    outcome = session.run(sim_scene.cfg.robot.start_pose, _always_yes)
    assert outcome.ended == "stopped early", outcome.stop_message
    estimate = session.controller.estimate
    assert estimate.translation_std_mm.max() <= 0.12
    assert estimate.rotation_std_deg.max() <= 0.012
    n = len(load_session(tmp_path / "s").frames)
    assert 8 <= n < 25
    # the predicted std is honest enough: the actual error of the quick solve is within 3 sigma
    # of the RMS target (position: sqrt(3) * 0.12 mm RMS over three axes)
    truth = sim_scene.truth
    X, X_true = estimate.model.T_mount_camera, truth.hand_eye.T_mount_camera
    err_mm = np.linalg.norm(X[:3, 3] - X_true[:3, 3]) * 1000
    err_deg = np.degrees(rotation_angle_between(X, X_true))
    assert err_mm < 3 * np.sqrt(3) * 0.12
    assert err_deg < 3 * np.sqrt(3) * 0.012
    # the uncertainty shrank as frames came in
    stds = [h[1] for h in session.controller.history]
    assert len(stds) >= 2 and stds[-1] < stds[0]


def test_on_a_real_arm_the_stop_says_more_frames_will_not_help(sim_scene, tmp_path):
    """The simulated cell's arm is 1.5 mm off (RMS) at the tool, so its common-mode floor (the
    'ur' preset's 1 mm per axis) exceeds the 0.5 mm target: the run stops when the part frames
    can shrink is within the target, never before FLOOR_STOP_MIN_FRAMES frames, or at the
    budget, and the camera's actual error is within 3 of the quick estimate's sigma."""
    from armcal.capture.guided.adaptive import FLOOR_STOP_MIN_FRAMES

    arm, camera = _devices(sim_scene)
    target = StopTarget(translation_mm=0.5, rotation_deg=0.05, min_frames=8, max_frames=30)
    session = _session(sim_scene, tmp_path / "s", arm, camera, target)
    outcome = session.run(sim_scene.cfg.robot.start_pose, _always_yes)
    n = len(load_session(tmp_path / "s").frames)
    assert outcome.ended == "stopped early"
    assert ("more frames will not help" in outcome.stop_message and n >= FLOOR_STOP_MIN_FRAMES) \
        or ("budget" in outcome.stop_message and n == 30), outcome.stop_message
    e = session.controller.estimate
    assert e.floor_translation_mm >= 1.0            # the preset's absolute accuracy, at least
    X, X_true = e.model.T_mount_camera, sim_scene.truth.hand_eye.T_mount_camera
    err_mm = np.linalg.norm(X[:3, 3] - X_true[:3, 3]) * 1000
    assert err_mm < 3 * np.linalg.norm(e.translation_std_mm)


def test_plan_is_saved_before_moving_and_a_declined_plan_moves_nothing(sim_scene, tmp_path):
    arm, camera = _devices(sim_scene)
    start = arm.read_pose().T_base_tcp
    session = _session(sim_scene, tmp_path / "s", arm, camera, StopTarget())
    with pytest.raises(PlanDeclined, match="not confirmed; nothing moved"):
        session.run(sim_scene.cfg.robot.start_pose, lambda plan, phase: False)
    assert np.allclose(arm.read_pose().T_base_tcp[:3, 3], start[:3, 3], atol=2e-4)
    assert load_session(tmp_path / "s").frames == []


def test_interrupted_guided_session_resumes_from_its_saved_plan(sim_scene, tmp_path):
    arm, camera = _devices(sim_scene)
    target = StopTarget(translation_mm=0.01, rotation_deg=0.001, min_frames=6, max_frames=9)
    session = _session(sim_scene, tmp_path / "s", arm, camera, target)
    fired = []

    def interrupt_in_phase_two(n: int) -> None:
        if n == 7 and not fired:  # seventh pose: inside the adaptive phase
            fired.append(n)
            threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT)).start()

    session.ui.after_pose = interrupt_in_phase_two
    with pytest.raises(KeyboardInterrupt):
        session.run(sim_scene.cfg.robot.start_pose, _always_yes)
    stored = load_session(tmp_path / "s")
    assert stored.closed_reason == "interrupted by the user (Ctrl-C)"
    plan, phase = load_plan(tmp_path / "s")
    assert phase == "adaptive" and len(plan.poses) > 9
    before = [f.plan_index for f in stored.frames]
    resumed = _session(sim_scene, tmp_path / "s", arm, camera, target, resume=True)
    outcome = resumed.run(sim_scene.cfg.robot.start_pose, _always_yes)
    final = load_session(tmp_path / "s")
    indices = [f.plan_index for f in final.frames]
    assert indices[:len(before)] == before, "frames stored before the interrupt were kept"
    assert len(indices) == len(set(indices)), "no pose was captured twice"
    assert len(final.frames) == 9 and outcome.ended == "stopped early"
    assert "budget" in outcome.stop_message
