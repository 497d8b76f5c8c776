"""The capture engine on the simulated cell: stores what it captures, handles protective stops,
arm link outages and camera unplugs (each on its own: the arm is not moved while the camera is
down), stale frames, and resumes after Ctrl-C or a closed session without losing or duplicating
a frame."""

from __future__ import annotations

import os
import signal
import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from armcal.capture.guided.engine import CaptureEngine, CaptureSettings, SessionAborted
from armcal.capture.guided.planner import Plan, PlannedPose
from armcal.capture.store.cell_config import RecoverySettings
from armcal.capture.store.session import SessionHeader, SessionWriter, load_session
from armcal.drivers.settings import SettleSettings
from armcal.drivers.sim.cell import build_sim_cell
from armcal.solver.detection.cascade import detect_board

from ..conftest import sim_cell_settings, true_poses


class ScriptedUI:
    """Answers confirmations from a list and runs a hook after each pose."""

    def __init__(self, answers=(), after_pose=None):
        self.answers = list(answers)
        self.questions: list[str] = []
        self.messages: list[str] = []
        self.after_pose = after_pose

    def confirm(self, question: str) -> bool:
        self.questions.append(question)
        return self.answers.pop(0) if self.answers else False

    def pose_status(self, done: int, total: int, message: str) -> None:
        self.messages.append(message)
        if self.after_pose is not None:
            self.after_pose(len(self.messages))


def _cell(sim_scene, **camera_overrides):
    arm, camera = build_sim_cell(sim_cell_settings(sim_scene.cfg, **camera_overrides),
                                 rng_seed=1)
    arm.connect()
    camera.open()
    return arm, camera


@pytest.fixture(scope="module")
def plan(sim_scene) -> Plan:
    poses = true_poses(sim_scene, 5, seed=21)
    return Plan(tuple(PlannedPose(k, T) for k, T in enumerate(poses)),
                start_T_base_tcp=sim_scene.cfg.robot.start_pose)


SETTINGS = CaptureSettings(speed=0.5, acceleration=1.0, settle=SettleSettings(dwell_s=0.1),
                           move_deadline_s=20.0)


def _engine(sim_scene, tmp_path, ui, arm, camera, resume=False):
    path = tmp_path / "session"
    writer = SessionWriter.resume(path) if resume else SessionWriter.create(
        path, SessionHeader(setup="eye-to-hand", board=sim_scene.cfg.board))
    board = sim_scene.cfg.board
    return CaptureEngine(arm, camera, writer, lambda img: detect_board(img, board), ui, SETTINGS)


def _plan_indices(path):
    return [f.plan_index for f in load_session(path).frames]


def test_every_pose_is_stored_with_its_pose_and_detection(sim_scene, plan, tmp_path):
    arm, camera = _cell(sim_scene)
    engine = _engine(sim_scene, tmp_path, ScriptedUI(), arm, camera)
    outcome = engine.run(plan)
    session = load_session(tmp_path / "session")
    assert _plan_indices(tmp_path / "session") == [0, 1, 2, 3, 4]
    assert outcome.ended == "completed" and session.closed_reason == "completed"
    for frame, pose in zip(session.frames, plan.poses):
        # reported poses carry the sim's 0.02 mm noise; the arm reached its target
        assert np.linalg.norm(frame.T_base_tcp[:3, 3] - pose.T_base_tcp[:3, 3]) < 1e-3
        assert frame.camera_time > frame.robot_time  # grabbed after the arm settled
        assert engine.detections[frame.id].found


def test_protective_stop_asks_and_recovers_on_yes(sim_scene, plan, tmp_path):
    arm, camera = _cell(sim_scene)
    ui = ScriptedUI(answers=[True],
                    after_pose=lambda n: arm.inject_protective_stop(0.05) if n == 1 else None)
    _engine(sim_scene, tmp_path, ui, arm, camera).run(plan)
    assert len(ui.questions) == 1 and "Protective stop at pose 2" in ui.questions[0]
    assert _plan_indices(tmp_path / "session") == [0, 1, 2, 3, 4]


def test_protective_stop_declined_stops_and_resumes_later(sim_scene, plan, tmp_path):
    arm, camera = _cell(sim_scene)
    ui = ScriptedUI(answers=[False],
                    after_pose=lambda n: arm.inject_protective_stop(0.05) if n == 2 else None)
    with pytest.raises(SessionAborted, match="protective stop"):
        _engine(sim_scene, tmp_path, ui, arm, camera).run(plan)
    session = load_session(tmp_path / "session")
    assert "protective stop" in session.closed_reason
    assert [s.plan_index for s in session.skips] == [2]
    assert not arm.state().ready  # never unlocked without a yes
    arm.recover_protective_stop()  # the user's yes, later
    _engine(sim_scene, tmp_path, ScriptedUI(), arm, camera, resume=True).run(plan)
    # the skipped pose is not retried automatically; nothing is stored twice
    assert _plan_indices(tmp_path / "session") == [0, 1, 3, 4]


class RecordingArm:
    """Delegates to a sim arm, recording when each motion command starts; ``on_settle(n)``
    runs at the start of the n-th wait_settled (the arm is at its pose then)."""

    def __init__(self, arm, on_settle=None):
        self.arm, self.on_settle = arm, on_settle
        self.limits = arm.limits
        self.moves: list[float] = []
        self.settles = 0

    def __getattr__(self, name):
        return getattr(self.arm, name)

    def move_to(self, T, **kw):
        self.moves.append(time.monotonic())
        return self.arm.move_to(T, **kw)

    def wait_settled(self, **kw):
        self.settles += 1
        if self.on_settle is not None:
            self.on_settle(self.settles)
        return self.arm.wait_settled(**kw)


FAST_RETRY = dict(retry_backoff_s=0.25, retry_backoff_max_s=1.0)


def test_arm_outage_of_2_s_is_ridden_out_with_backoff(sim_scene, plan, tmp_path):
    arm, camera = _cell(sim_scene)
    restored = {}

    def drop_then_restore(n):
        if n == 1:
            arm.drop_link()
            restored["t0"] = time.monotonic()
            threading.Timer(2.0, arm.restore_link).start()

    ui = ScriptedUI(after_pose=drop_then_restore)
    engine = _engine(sim_scene, tmp_path, ui, arm, camera)
    engine.settings = replace(SETTINGS, recovery=RecoverySettings(arm_retry_budget_s=10.0,
                                                                **FAST_RETRY))
    outcome = engine.run(plan)
    assert _plan_indices(tmp_path / "session") == [0, 1, 2, 3, 4]  # the pose was tried again
    assert outcome.skipped == [] and outcome.ended == "completed"
    back = [m for m in ui.messages if m.startswith("reconnected to the arm after")]
    assert len(back) == 1 and any("link to the arm lost at pose 2" in m for m in ui.messages)
    waited = float(back[0].split("after ")[1].split(" s")[0])
    print(f"\narm outage 2 s: {back[0]}")
    assert 2.0 <= waited < 2.0 + 1.0 + 1.0  # + one backoff step (1 s) + slack


def test_arm_link_down_for_good_closes_the_session_within_its_budget(sim_scene, plan, tmp_path):
    arm, camera = _cell(sim_scene)
    ui = ScriptedUI(after_pose=lambda n: arm.drop_link() if n == 1 else None)
    engine = _engine(sim_scene, tmp_path, ui, arm, camera)
    engine.settings = replace(SETTINGS, recovery=RecoverySettings(arm_retry_budget_s=3.0,
                                                                **FAST_RETRY))
    t0 = time.monotonic()
    with pytest.raises(SessionAborted, match=r"link to the arm lost at pose 2 and not back after "
                       r"\d+ reconnect attempts in [\d.]+ s \(budget 3 s\)") as info:
        engine.run(plan)
    elapsed = time.monotonic() - t0
    print(f"\narm down for good: exit {info.value.exit_code} after {elapsed:.1f} s: {info.value}")
    assert info.value.exit_code == 1
    assert elapsed < 3.0 + 5.0  # the budget, plus one pose and the final stop attempt
    session = load_session(tmp_path / "session")
    assert [f.plan_index for f in session.frames] == [0]
    assert session.skips == []  # pose 2 has no record: --resume tries it again
    assert "budget 3 s" in session.closed_reason
    arm.restore_link()
    arm.connect()
    _engine(sim_scene, tmp_path, ScriptedUI(), arm, camera, resume=True).run(plan)
    assert _plan_indices(tmp_path / "session") == [0, 1, 2, 3, 4]


def test_camera_unplugged_for_6_s_is_reopened_without_moving_the_arm(sim_scene, plan, tmp_path):
    sim_arm, camera = _cell(sim_scene)
    unplugged = {}

    def unplug_at_the_third_pose(n):
        if n == 3:
            unplugged["t"] = time.monotonic()
            camera.unplug(6.0)

    arm = RecordingArm(sim_arm, on_settle=unplug_at_the_third_pose)
    ui = ScriptedUI()
    engine = _engine(sim_scene, tmp_path, ui, arm, camera)
    engine.settings = replace(SETTINGS, recovery=RecoverySettings(camera_retry_budget_s=20.0))
    outcome = engine.run(plan)
    t_unplug = unplugged["t"]
    t_back = next(t for t, ok in camera.opens if ok and t > t_unplug)
    failed_opens = [t for t, ok in camera.opens if not ok]
    print(f"\ncamera unplugged 6 s: back {t_back - t_unplug:.2f} s later after "
          f"{len(failed_opens)} failed reopens; messages: "
          f"{[m for m in ui.messages if 'camera' in m]}")
    # capture continued after the replug: every pose stored, none skipped
    assert _plan_indices(tmp_path / "session") == [0, 1, 2, 3, 4] and outcome.skipped == []
    assert 6.0 <= t_back - t_unplug < 6.0 + 2.0 + 1.5  # + a backoff step (<= 2 s) + slack
    assert len(failed_opens) >= 2  # retried with backoff, not given up at the first try
    # the arm was not moved while the camera was down: no motion command, no motion
    assert not [t for t in arm.moves if t_unplug <= t <= t_back]
    T_down = [sim_arm.true_pose_at(t) for t in np.linspace(t_unplug, t_back, 25)]
    assert max(np.abs(T - T_down[0]).max() for T in T_down) < 1e-9
    assert any("camera lost at pose 3" in m and "the arm stays where it is" in m
               for m in ui.messages)
    assert not any("arm" in m and "reconnect" in m for m in ui.messages)  # not an arm fault
    frame3 = load_session(tmp_path / "session").frames[2]
    assert frame3.camera_time > t_back  # grabbed at the same pose after the replug


def test_camera_that_stays_unplugged_closes_the_session(sim_scene, plan, tmp_path):
    sim_arm, camera = _cell(sim_scene)
    arm = RecordingArm(sim_arm, on_settle=lambda n: camera.unplug() if n == 2 else None)
    engine = _engine(sim_scene, tmp_path, ScriptedUI(), arm, camera)
    engine.settings = replace(SETTINGS, recovery=RecoverySettings(camera_retry_budget_s=3.0,
                                                                **FAST_RETRY))
    t0 = time.monotonic()
    with pytest.raises(SessionAborted, match=r"camera lost at pose 2 and not back after \d+ "
                       r"reopen attempts .*budget 3 s.*device not found.*the arm was not "
                       r"moved meanwhile") as info:
        engine.run(plan)
    elapsed = time.monotonic() - t0
    print(f"\ncamera gone for good: exit {info.value.exit_code} after {elapsed:.1f} s")
    assert info.value.exit_code == 1
    assert len(arm.moves) == 2  # poses 1 and 2; nothing after the camera went
    session = load_session(tmp_path / "session")
    assert [f.plan_index for f in session.frames] == [0] and session.skips == []
    camera.replug()
    camera.open()
    _engine(sim_scene, tmp_path, ScriptedUI(), arm, camera, resume=True).run(plan)
    assert _plan_indices(tmp_path / "session") == [0, 1, 2, 3, 4]


def test_stale_frames_are_never_stored(sim_scene, plan, tmp_path):
    arm, camera = _cell(sim_scene, stale_buffers=True)  # the camera does not flush
    short = Plan(plan.poses[:2], start_T_base_tcp=plan.start_T_base_tcp)
    outcome = _engine(sim_scene, tmp_path, ScriptedUI(), arm, camera).run(short)
    assert outcome.frames == []
    assert all("older than the settle moment" in reason for _, reason in outcome.skipped)


class InterruptingArm:
    """Delegates to a sim arm; a real SIGINT (Ctrl-C) arrives during the ``n``-th move."""

    def __init__(self, arm, n: int):
        self.arm, self.n, self.calls, self.stopped = arm, n, 0, False
        self.limits = arm.limits

    def __getattr__(self, name):
        return getattr(self.arm, name)

    def move_to(self, T, **kw):
        self.calls += 1
        if self.calls == self.n:
            threading.Timer(
                0.1, os.kill, (os.getpid(), signal.SIGINT)).start()
        return self.arm.move_to(T, **kw)

    def stop(self):
        self.stopped = True
        self.arm.stop()


def test_interrupt_then_resume_loses_and_duplicates_nothing(sim_scene, plan, tmp_path):
    arm, camera = _cell(sim_scene)
    interrupting = InterruptingArm(arm, n=3)
    with pytest.raises(KeyboardInterrupt):
        _engine(sim_scene, tmp_path, ScriptedUI(), interrupting, camera).run(plan)
    assert interrupting.stopped, "Ctrl-C must stop the arm"
    time.sleep(1.0)  # braking takes a moment, as on a real arm
    first = arm.read_pose().T_base_tcp[:3, 3]
    time.sleep(0.3)
    assert np.allclose(arm.read_pose().T_base_tcp[:3, 3], first, atol=2e-4), \
        "the arm kept moving after Ctrl-C"
    target = plan.poses[2].T_base_tcp[:3, 3]
    assert np.linalg.norm(first - target) > 0.01, "the arm went on to its target after Ctrl-C"
    session = load_session(tmp_path / "session")
    assert session.closed_reason == "interrupted by the user (Ctrl-C)"
    assert [f.plan_index for f in session.frames] == [0, 1]
    _engine(sim_scene, tmp_path, ScriptedUI(), arm, camera, resume=True).run(plan)
    session = load_session(tmp_path / "session")
    assert [f.plan_index for f in session.frames] == [0, 1, 2, 3, 4]
    assert [f.id for f in session.frames] == ["f0001", "f0002", "f0003", "f0004", "f0005"]
    assert session.closed_reason == "completed"
