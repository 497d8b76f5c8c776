"""The simulated arm: finite-speed motion, refusals that move nothing, faults, freedrive."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from armcal.core.errors import DeviceError, LinkLostError, ProtectiveStopError, SafetyError
from armcal.core.transforms import T_from_ur_pose, rotation_angle_between
from armcal.drivers.protocols import Arm
from armcal.drivers.settings import MotionLimits
from armcal.drivers.sim.arm import SimArm, SimArmSettings

LIMITS = MotionLimits(workspace_min=[0.1, -0.5, 0.05], workspace_max=[0.8, 0.6, 0.8],
                      max_speed=0.25, max_acceleration=1.0, max_joint_speed=0.6,
                      max_joint_acceleration=1.2)
START = T_from_ur_pose([0.45, 0.10, 0.40, 0.6277, 1.1722, 1.8527])
OFFSET = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0])


def _arm(**kw) -> SimArm:
    settings = SimArmSettings(limits=LIMITS, start_pose=START, tcp_offset=OFFSET, **kw)
    arm = SimArm(settings, rng=np.random.default_rng(1))
    arm.connect()
    return arm


def _shifted(dx=0.0, dy=0.0, dz=0.0) -> np.ndarray:
    T = START.copy()
    T[:3, 3] += [dx, dy, dz]
    return T


def _move(arm, T, speed=0.2, acceleration=1.0, deadline_s=5.0, kind="linear"):
    return arm.move_to(T, speed=speed, acceleration=acceleration, deadline_s=deadline_s,
                       kind=kind)


def _assert_at(arm, T, atol=1e-9):
    now = time.monotonic()
    np.testing.assert_allclose(arm.true_pose_at(now)[:3, 3], T[:3, 3], atol=atol)
    assert rotation_angle_between(arm.true_pose_at(now), T) < 1e-9 + atol


def test_implements_the_protocol():
    assert isinstance(_arm(), Arm)


def test_linear_move_takes_the_trapezoid_time_and_reaches_the_target():
    arm = _arm()
    target = _shifted(dx=0.1)
    t0 = time.monotonic()
    sample = _move(arm, target)
    elapsed = time.monotonic() - t0
    # 0.1 m at 0.2 m/s, 1 m/s^2: 0.2 s up, 0.3 s cruise, 0.2 s down
    assert 0.69 <= elapsed < 1.2  # upper bound loose: a loaded CI
    np.testing.assert_allclose(sample.T_base_tcp, target, atol=1e-12)  # noise-free by default
    _assert_at(arm, target)
    np.testing.assert_allclose(sample.tcp_offset, OFFSET)
    assert sample.joints.shape == (6,) and np.all(np.isfinite(sample.joints))
    # the true pose in the past: halfway at mid-move (symmetric profile), start before it began
    mid = arm.true_pose_at(t0 + 0.35)[:3, 3]
    assert abs(mid[0] - (START[0, 3] + 0.05)) < 0.2 * 0.01  # within 10 ms of travel
    np.testing.assert_allclose(arm.true_pose_at(t0 - 1.0), START, atol=1e-12)


def test_reported_speed_is_the_commanded_speed_while_cruising_and_time_scale_shortens_moves():
    arm = _arm(time_scale=0.5)
    speeds = []

    def sample_speed():
        time.sleep(0.17)  # mid-cruise: cruise runs 0.1 .. 0.25 s of wall time
        speeds.append(arm.read_pose().tcp_speed)

    sampler = threading.Thread(target=sample_speed)
    t0 = time.monotonic()
    sampler.start()
    _move(arm, _shifted(dx=0.1))
    elapsed = time.monotonic() - t0
    sampler.join()
    assert 0.34 <= elapsed < 0.8  # 0.7 simulated s at 2x
    np.testing.assert_allclose(speeds[0][:3], [0.2, 0.0, 0.0], atol=1e-9)


def test_joint_move_rotates_at_finite_speed():
    arm = _arm()
    target = START @ T_from_ur_pose([0, 0, 0, 0.0, 0.0, 0.3])  # 0.3 rad about the tool z
    t0 = time.monotonic()
    _move(arm, target, speed=0.6, acceleration=1.2, kind="joint")
    elapsed = time.monotonic() - t0
    # 0.3 rad at 0.6 rad/s, 1.2 rad/s^2 (triangular: 2 sqrt(0.3 / 1.2) = 1.0 s)
    assert 0.99 <= elapsed < 1.5
    _assert_at(arm, target)


@pytest.mark.parametrize("target, kw, fragment", [
    (_shifted(dx=0.5), {}, "outside the workspace box"),
    (_shifted(dz=-0.36), {}, "outside the workspace box"),
    (_shifted(dx=0.1), {"speed": 0.3}, "exceeds the limit 0.25 m/s"),
    (_shifted(dx=0.1), {"acceleration": 2.0}, r"exceeds the limit 1 m/s\^2"),
    (_shifted(dx=0.1), {"speed": 1.0, "kind": "joint"}, "exceeds the limit 0.6 rad/s"),
    (_shifted(dx=0.1), {"speed": float("nan")}, "finite and positive"),
    (np.full((4, 4), np.nan), {}, "NaN"),
    (_shifted(dx=0.34, dy=0.45), {}, "not reachable"),   # in the box, out of reach
], ids=["box-x", "box-z", "speed", "acceleration", "joint-speed", "nan-speed", "nan-pose",
        "reach"])
def test_refused_moves_raise_safety_error_and_nothing_moves(target, kw, fragment):
    arm = _arm()
    t0 = time.monotonic()
    with pytest.raises(SafetyError, match=fragment):
        _move(arm, target, **kw)
    assert time.monotonic() - t0 < 0.3
    np.testing.assert_allclose(arm.true_pose_at(time.monotonic() + 10.0), START, atol=1e-12)
    assert arm.read_pose().tcp_speed is not None and not np.any(arm.read_pose().tcp_speed)


def test_ur_rtde_ceilings_hold_above_loose_configured_limits():
    from armcal.drivers.sim.arm import SIM_HARD_LIMITS
    from armcal.drivers.ur.settings import UR_RTDE_HARD_LIMITS

    assert SIM_HARD_LIMITS == UR_RTDE_HARD_LIMITS  # the sim refuses what ur_rtde refuses
    loose = MotionLimits(LIMITS.workspace_min, LIMITS.workspace_max, max_joint_speed=10.0)
    arm = SimArm(SimArmSettings(limits=loose, start_pose=START))
    arm.connect()
    with pytest.raises(SafetyError, match="joint speed 3.5 rad/s exceeds the limit 3.14 rad/s"):
        _move(arm, _shifted(dx=0.1), speed=3.5, kind="joint")


def test_a_path_through_the_unreachable_core_is_refused():
    # both ends in the box and in reach, but the straight line passes near the shoulder
    a = T_from_ur_pose([0.40, -0.30, 0.20, 0.0, 3.14159, 0.0])
    b = T_from_ur_pose([0.25, 0.30, 0.20, 0.0, 3.14159, 0.0])
    arm = SimArm(SimArmSettings(limits=LIMITS, start_pose=a, reach_min=0.35))
    arm.connect()
    with pytest.raises(SafetyError, match="path at .* not reachable"):
        _move(arm, b)
    np.testing.assert_allclose(arm.true_pose_at(time.monotonic() + 10), a, atol=1e-12)


def test_protective_stop_mid_move():
    arm = _arm()
    target = _shifted(dx=0.1)
    arm.inject_protective_stop(after_s=0.2)
    t0 = time.monotonic()
    with pytest.raises(ProtectiveStopError, match="protective stop during the move"):
        _move(arm, target)
    assert time.monotonic() - t0 < 0.8  # stopped at 0.2 s, braked at 3 m/s^2 from 0.2 m/s
    x = arm.true_pose_at(time.monotonic())[0, 3]
    assert START[0, 3] + 0.015 < x < START[0, 3] + 0.04  # short of the target
    state = arm.state()
    assert state.protective_stopped and state.safety_mode == 3
    assert "protective stop is active" in state.problems()
    with pytest.raises(ProtectiveStopError):  # refused, nothing moves
        _move(arm, target)
    assert arm.true_pose_at(time.monotonic() + 5)[0, 3] == pytest.approx(x, abs=1e-12)
    arm.recover_protective_stop()
    assert arm.state().ready
    _move(arm, target)
    _assert_at(arm, target)


def test_protective_stop_while_idle_shows_in_the_state():
    arm = _arm()
    arm.inject_protective_stop(after_s=0.05)
    assert arm.state().ready
    time.sleep(0.06)
    assert arm.state().protective_stopped


def test_dropped_link_raises_within_the_deadline_and_the_controller_finishes_the_move():
    arm = _arm(link_timeout_s=0.2)
    target = _shifted(dx=0.1)
    t0 = time.monotonic()  # before the timer starts: the drop is at t0 + 0.1 s or later
    threading.Timer(0.1, arm.drop_link).start()
    with pytest.raises(LinkLostError, match="link lost during the move"):
        _move(arm, target, deadline_s=2.0)
    assert 0.28 <= time.monotonic() - t0 < 0.8
    with pytest.raises(LinkLostError):
        arm.read_pose()
    with pytest.raises(LinkLostError):
        _move(arm, START)
    assert not arm.state().connected and arm.state().problems() == ["not connected"]
    arm.restore_link()
    time.sleep(0.5)
    _assert_at(arm, target)
    np.testing.assert_allclose(arm.read_pose().T_base_tcp, target, atol=1e-12)


def test_dropped_link_raises_at_the_deadline_when_that_is_sooner():
    arm = _arm(link_timeout_s=5.0)
    t0 = time.monotonic()
    threading.Timer(0.05, arm.drop_link).start()
    with pytest.raises(LinkLostError):
        _move(arm, _shifted(dx=0.1), deadline_s=0.3)
    assert 0.29 <= time.monotonic() - t0 < 0.8


def test_expired_deadline_stops_the_arm():
    arm = _arm()
    t0 = time.monotonic()
    with pytest.raises(LinkLostError, match="deadline of 0.3 s"):
        _move(arm, _shifted(dx=0.1), deadline_s=0.3)
    assert time.monotonic() - t0 < 0.9
    x_end = arm.true_pose_at(time.monotonic() + 10)[0, 3]
    assert START[0, 3] + 0.02 < x_end < START[0, 3] + 0.06


def test_stop_from_another_thread_interrupts_the_move():
    arm = _arm()
    threading.Timer(0.2, arm.stop).start()
    with pytest.raises(SafetyError, match="stopped before reaching the target"):
        _move(arm, _shifted(dx=0.1))
    assert arm.true_pose_at(time.monotonic() + 10)[0, 3] < START[0, 3] + 0.05
    assert arm.state().ready  # a requested stop is not a protective stop
    arm.stop()  # idle: never raises


def test_wait_settled_waits_for_the_dwell_and_times_out_while_moving():
    arm = _arm()
    _move(arm, _shifted(dx=0.05))
    t0 = time.monotonic()
    sample = arm.wait_settled(dwell_s=0.1, timeout_s=1.0)
    assert 0.1 <= sample.timestamp - t0 < 0.2
    arm.set_freedrive(True)
    with pytest.raises(SafetyError, match="freedrive"):
        _move(arm, START)
    arm.guide_by_hand(START, duration_s=1.0)
    with pytest.raises(DeviceError, match="did not settle within 0.3 s"):
        arm.wait_settled(dwell_s=0.1, timeout_s=0.3)
    arm.set_freedrive(False)


def test_reported_pose_noise_has_the_configured_spread():
    arm = _arm(noise_translation_m=1e-4, noise_rotation_rad=2e-4)
    samples = [arm.read_pose().T_base_tcp for _ in range(400)]
    dp = np.array([T[:3, 3] - START[:3, 3] for T in samples])
    angles = np.array([rotation_angle_between(T, START) for T in samples])
    assert np.std(dp, axis=0) == pytest.approx([1e-4] * 3, rel=0.2)
    # the angle of a 3-D isotropic rotation-vector noise has RMS sqrt(3) sigma
    assert np.sqrt(np.mean(angles ** 2)) == pytest.approx(np.sqrt(3) * 2e-4, rel=0.2)
    _assert_at(arm, START)  # the truth is not noisy


@pytest.mark.parametrize("fault, problem", [
    ("protective_stop", "protective stop is active"),
    ("program_stopped", "control program is not running"),
    ("emergency_stop", "emergency stop is engaged"),
])
def test_configured_faults_show_in_the_state(fault, problem):
    arm = _arm(fault=fault)
    assert problem in arm.state().problems()
    with pytest.raises(SafetyError):
        _move(arm, _shifted(dx=0.05))


def test_unreachable_controller_and_calls_before_connect():
    arm = SimArm(SimArmSettings(limits=LIMITS, start_pose=START, fault="unreachable"))
    with pytest.raises(DeviceError, match="not reachable"):
        arm.connect()
    idle = SimArm(SimArmSettings(limits=LIMITS, start_pose=START))
    with pytest.raises(DeviceError, match="not connected"):
        idle.read_pose()
    idle.close()
    idle.close()
