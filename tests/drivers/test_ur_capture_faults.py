"""The capture engine driving URArm (the real ur_rtde client) against the fake controller while
its link fails: a 2 s outage mid-move is ridden out (the arm is stopped, reconnected with
backoff, the pose tried again, no pose lost); an outage longer than the budget closes the
session, resumable. The camera is a stand-in that always sees the board."""

from __future__ import annotations

import time
from dataclasses import replace

import pytest

from armcal.capture.guided.engine import CaptureEngine, CaptureSettings, SessionAborted
from armcal.capture.guided.planner import Plan, PlannedPose
from armcal.capture.store.cell_config import RecoverySettings
from armcal.capture.store.session import SessionHeader, SessionWriter, load_session
from armcal.core.transforms import T_from_ur_pose
from armcal.drivers.settings import SettleSettings
from armcal.solver.board import board_from_dict
from armcal.solver.detection.types import Detection

from .conftest import BoardCamera
from .test_ur_adapter import START_POSE, make_arm, shifted
from .test_ur_faults import _fault_time, _restore_after

pytest.importorskip("rtde_receive", reason="ur_rtde is not installed")

BOARD = board_from_dict({"type": "checkerboard", "inner_corners": [9, 6], "square_size": 0.025})
SETTINGS = CaptureSettings(kind="linear", speed=0.05, acceleration=1.0,
                           settle=SettleSettings(dwell_s=0.1), move_deadline_s=20.0,
                           recovery=RecoverySettings(retry_backoff_s=0.5, retry_backoff_max_s=1.0))
MARGIN_S = 3.0


class UI:
    def __init__(self):
        self.messages: list[tuple[float, str]] = []

    def confirm(self, question: str) -> bool:
        return False

    def pose_status(self, done: int, total: int, message: str) -> None:
        self.messages.append((time.monotonic(), message))


def _run(fake, tmp_path, settings, resume=False):
    arm = make_arm(fake.host)
    start = T_from_ur_pose(START_POSE)  # the fake's pose at power-on
    # the first move is 200 mm (4 s at 50 mm/s: the outage starts and ends during it)
    poses = tuple(PlannedPose(k, shifted(start, dx=0.2 - 0.04 * k, dy=0.01 * (k % 2)))
                  for k in range(4))
    path = tmp_path / "session"
    writer = SessionWriter.resume(path) if resume else SessionWriter.create(
        path, SessionHeader(setup="eye-to-hand", board=BOARD))
    ui = UI()
    engine = CaptureEngine(arm, BoardCamera(), writer, lambda image: Detection(False, reason="-"),
                           ui, settings)
    engine.camera.open()
    return arm, engine, Plan(poses, start_T_base_tcp=start), ui


def test_outage_of_2_s_mid_move_is_ridden_out(fake_ur, tmp_path):
    arm, engine, plan, ui = _run(fake_ur, tmp_path, SETTINGS)
    fake_ur.request("fault_after", ms=300, then="drop")  # during the first move
    restored = _restore_after(fake_ur, 2.0)
    t0 = time.monotonic()
    try:
        outcome = engine.run(plan)
    finally:
        arm.close()
    elapsed = time.monotonic() - t0
    t_fault = _fault_time(fake_ur)
    stops = fake_ur.stops()
    back = [m for _, m in ui.messages if m.startswith("reconnected to the arm")]
    print(f"\n2 s outage mid-capture: run {elapsed:.1f} s; {back}; stops: "
          f"{[(s['via'], round(s['mono'] - t_fault, 2)) for s in stops]}")
    session = load_session(tmp_path / "session")
    assert [f.plan_index for f in session.frames] == [0, 1, 2, 3]  # the pose was tried again
    assert outcome.skipped == [] and session.closed_reason == "completed"
    lost = [m for _, m in ui.messages if m.startswith("link to the arm lost at pose 1")]
    assert lost and "stop sent via dashboard 'stop'" in lost[0]
    assert stops[0]["via"] == "dashboard stop" and stops[0]["moving"]  # stopped mid-move
    assert 0 <= stops[0]["mono"] - restored["t"] < 0.2 + MARGIN_S
    assert len(back) == 1
    moves = [m for m in fake_ur.moves() if m["name"] == "moveL"]
    assert len(moves) == 5  # pose 1 twice, then poses 2-4
    assert elapsed < 4.5 + 3 * 1.5 + 2.0 + 1.0 + 2.0 + MARGIN_S  # moves, outage, backoff, confirm


def test_outage_longer_than_the_budget_closes_the_session(fake_ur, tmp_path):
    budget = 4.0
    settings = replace(SETTINGS, recovery=RecoverySettings(
        **{**SETTINGS.recovery.model_dump(), "arm_retry_budget_s": budget}))
    arm, engine, plan, ui = _run(fake_ur, tmp_path, settings)
    fake_ur.request("fault_after", ms=300, then="drop")
    t0 = time.monotonic()
    with pytest.raises(SessionAborted) as info:
        engine.run(plan)
    elapsed = time.monotonic() - t0
    t_lost = next(t for t, m in ui.messages if m.startswith("link to the arm lost"))
    print(f"\noutage beyond the budget: exit {info.value.exit_code} after {elapsed:.1f} s "
          f"({time.monotonic() - t_lost:.1f} s after the loss was reported): {info.value}")
    assert info.value.exit_code == 1
    assert "not back after" in str(info.value) and f"(budget {budget:g} s)" in str(info.value)
    # the budget, then the final stop attempt (stop_retry_s 3 s) on the way out
    assert time.monotonic() - t_lost < budget + 3.0 + MARGIN_S
    session = load_session(tmp_path / "session")
    assert session.frames == [] and session.skips == []
    assert f"budget {budget:g} s" in session.closed_reason
    arm.close()
    fake_ur.request("restore")
    arm, engine, plan, _ = _run(fake_ur, tmp_path, SETTINGS, resume=True)
    try:
        engine.run(plan)
    finally:
        arm.close()
    session = load_session(tmp_path / "session")
    assert [f.plan_index for f in session.frames] == [0, 1, 2, 3] and session.skips == []
