"""Unit tests of the UR adapter's pure parts: pre-move checks, settings, error translation."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.core.errors import (
    DeviceError,
    InputError,
    LinkLostError,
    ProtectiveStopError,
    SafetyError,
)
from armcal.core.transforms import T_from_ur_pose
from armcal.drivers.protocols import Arm, ArmState
from armcal.drivers.safety import (
    check_motion,
    check_state,
    check_target,
    check_vector,
    describe_pose,
)
from armcal.drivers.settings import MotionLimits
from armcal.drivers.ur.arm import URArm
from armcal.drivers.ur.arrival import pose_error, reached
from armcal.drivers.ur.link import translate
from armcal.drivers.ur.settings import UR_RTDE_HARD_LIMITS, URSettings

LIMITS = MotionLimits(workspace_min=np.array([-0.5, -0.5, 0.1]),
                      workspace_max=np.array([0.5, 0.5, 0.7]),
                      max_speed=0.3, max_acceleration=1.0, max_joint_speed=0.8,
                      max_joint_acceleration=1.5)
POSE = [0.3, -0.2, 0.4, np.pi, 0.0, 0.0]
READY = dict(connected=True, robot_mode=7, safety_mode=1, protective_stopped=False,
             emergency_stopped=False, program_running=True, remote_control=True,
             speed_fraction=1.0)


def translated(T: np.ndarray, d) -> np.ndarray:
    out = T.copy()
    out[:3, 3] += d
    return out


def test_check_target_returns_the_ur_pose():
    pose = check_target(T_from_ur_pose(POSE), LIMITS)
    np.testing.assert_allclose(T_from_ur_pose(pose), T_from_ur_pose(POSE), atol=1e-12)
    assert pose.shape == (6,)


@pytest.mark.parametrize("edit, words", [
    (lambda T: T[:3], "shape"),
    (lambda T: np.where(np.eye(4, dtype=bool), np.nan, T), "NaN"),
    (lambda T: T * np.diag([1.0, 1.0, -1.0, 1.0]), "determinant"),
    (lambda T: T @ np.diag([1.2, 1.0, 1.0, 1.0]), "orthonormal"),
    (lambda T: np.vstack([T[:3], [0.0, 0.0, 1.0, 1.0]]), "last row"),
    (lambda T: translated(T, [0.25, 0, 0]), "outside the workspace box"),
    (lambda T: translated(T, [0, 0, -0.35]), "outside the workspace box"),
])
def test_check_target_refuses(edit, words):
    with pytest.raises(SafetyError, match=words):
        check_target(edit(T_from_ur_pose(POSE)), LIMITS)


def test_box_edges_are_inside():
    T = T_from_ur_pose(POSE)
    T[:3, 3] = [0.5, -0.5, 0.1]
    check_target(T, LIMITS)
    T[2, 3] = 0.1 - 1e-9
    with pytest.raises(SafetyError, match="outside the workspace box"):
        check_target(T, LIMITS)


@pytest.mark.parametrize("speed, acc, kind, words", [
    (0.31, 0.5, "linear", "speed 0.31 m/s exceeds the limit 0.3"),
    (0.2, 1.01, "linear", "acceleration 1.01 m/s\\^2 exceeds"),
    (0.81, 0.5, "joint", "joint speed 0.81 rad/s exceeds the limit 0.8"),
    (0.5, 1.6, "joint", "joint acceleration 1.6"),
    (float("nan"), 0.5, "linear", "finite and positive"),
    (0.1, float("inf"), "linear", "finite and positive"),
    (0.0, 0.5, "joint", "finite and positive"),
    (-0.1, 0.5, "joint", "finite and positive"),
    ("fast", 0.5, "joint", "not a number"),
    (0.1, 0.5, "spline", "kind must be"),
])
def test_check_motion_refuses(speed, acc, kind, words):
    with pytest.raises(SafetyError, match=words):
        check_motion(speed, acc, kind, LIMITS)


def test_check_motion_accepts_values_at_the_limits_and_applies_ur_hard_limits():
    check_motion(0.3, 1.0, "linear", LIMITS)
    check_motion(0.8, 1.5, "joint", LIMITS)
    # configured limits can never lift ur_rtde's own (3.14 rad/s): a MotionLimits built
    # directly with a higher limit still refuses
    loose = MotionLimits(LIMITS.workspace_min, LIMITS.workspace_max, max_joint_speed=10.0)
    with pytest.raises(SafetyError, match="exceeds the limit 3.14"):
        check_motion(3.5, 1.0, "joint", loose, UR_RTDE_HARD_LIMITS)
    check_motion(3.5, 1.0, "joint", loose)  # without a driver's ceilings: the configured limit


def test_check_vector_checks_length_and_finiteness():
    assert check_vector(np.arange(6), 6, "q") == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    with pytest.raises(SafetyError, match="expected 6 values, got 5"):
        check_vector(np.zeros(5), 6, "q")
    with pytest.raises(SafetyError, match="NaN"):
        check_vector([0, 0, 0, 0, 0, np.nan], 6, "q")


@pytest.mark.parametrize("changes, error, words", [
    (dict(connected=False), LinkLostError, "not connected"),
    (dict(protective_stopped=True, safety_mode=3), ProtectiveStopError,
     "protective stop is active.*recover_protective_stop"),
    (dict(emergency_stopped=True, safety_mode=7), ProtectiveStopError,
     "emergency stop is engaged.*pendant"),
    (dict(robot_mode=5), SafetyError, "robot mode is 5 \\(idle\\)"),
    (dict(program_running=False), SafetyError, "control program is not running"),
    (dict(remote_control=False), SafetyError, "remote control"),
    (dict(speed_fraction=0.0), SafetyError, "speed slider"),
    (dict(safety_mode=9), SafetyError, "safety mode is 9 \\(fault\\)"),
])
def test_check_state_refuses(changes, error, words):
    with pytest.raises(error, match=words):
        check_state(ArmState(**{**READY, **changes}))


def test_check_state_accepts_ready_and_reduced_mode():
    check_state(ArmState(**READY))
    check_state(ArmState(**{**READY, "safety_mode": 2, "remote_control": None}))
    assert not issubclass(SafetyError, ProtectiveStopError)  # plain refusals are no stops


def test_pose_error_and_reached():
    a = np.array(POSE)
    b = a.copy()
    b[0] += 0.002
    position, rotation = pose_error(a, b)
    assert position == pytest.approx(0.002) and rotation == pytest.approx(0.0, abs=1e-9)
    assert reached(a, b, 0.0021, 1e-3) and not reached(a, b, 0.0019, 1e-3)
    # the same orientation written as rotvec w and w - 2 pi w/|w| is the same pose
    c = a.copy()
    c[3:] = a[3:] * (1 - 2 * np.pi / np.linalg.norm(a[3:]))
    assert reached(a, c, 1e-9, 1e-9)
    assert describe_pose(a) == "[300.0, -200.0, 400.0] mm, rotvec [180.0, 0.0, 0.0] deg"


def test_settings_from_dict_reads_every_kind_of_value():
    s = URSettings.from_dict({
        "host": " 10.0.0.5 ", "frequency": 500, "upload_script": False,
        "reconnect_attempts": 5, "stale_after_s": 0.25,
        "limits": {"workspace_min": [-1, -1, 0], "workspace_max": [1, 1, 1], "max_speed": 0.4},
    }, "robots/ur5e.yaml")
    assert (s.host, s.frequency, s.upload_script, s.reconnect_attempts) == \
        ("10.0.0.5", 500.0, False, 5)
    assert s.limits.max_speed == 0.4 and s.limits.max_joint_speed == 0.5
    np.testing.assert_array_equal(s.limits.workspace_max, [1, 1, 1])
    assert URSettings(host="r").check_remote_control is True


@pytest.mark.parametrize("mapping, words", [
    ({}, "missing key 'host'"),
    ({"host": ""}, "'host' must be a non-empty string, got ''"),
    ({"host": "r", "frequncy": 125}, "unknown key 'frequncy' \\(did you mean 'frequency'\\?"),
    ({"host": "r", "frequency": "fast"}, "'frequency' must be a positive number, got 'fast'"),
    ({"host": "r", "frequency": -5}, "'frequency' must be a positive number, got -5"),
    ({"host": "r", "stale_after_s": float("nan")},
     "'stale_after_s' must be a positive number, got nan"),
    ({"host": "r", "upload_script": "yes"}, "'upload_script' must be true or false"),
    ({"host": "r", "reconnect_attempts": 0}, "'reconnect_attempts' must be an integer >= 1, got 0"),
    ({"host": "r", "reconnect_attempts": True}, "'reconnect_attempts' must be an integer"),
    ({"host": "r", "limits": [1, 2]}, "'limits' must be a mapping"),
    ({"host": "r", "limits": {"workspace_max": [1, 1, 1]}}, "missing key 'limits.workspace_min'"),
    ({"host": "r", "limits": {"workspace_min": [0, 0], "workspace_max": [1, 1, 1]}},
     "'limits.workspace_min' must be a list of 3 numbers"),
    ({"host": "r", "limits": {"workspace_min": [1, 0, 0], "workspace_max": [1, 1, 1]}},
     "must be below workspace_max"),
    ({"host": "r", "limits": {"workspace_min": [0, 0, 0], "workspace_max": [1, 1, 1],
                              "max_speed": 0}}, "'limits.max_speed' must be a positive number"),
    ({"host": "r", "limits": {"workspace_min": [0, 0, 0], "workspace_max": [1, 1, 1],
                              "max_speed": 4.0}},
     "'limits.max_speed' = 4.0 m/s exceeds ur_rtde's hard limit 3.0 m/s"),
    ({"host": "r", "limits": {"workspace_min": [0, 0, 0], "workspace_max": [1, 1, 1],
                              "speed": 1}},
     "unknown key 'limits.speed' \\(did you mean 'max_speed'"),
])
def test_settings_from_dict_names_the_file_and_key(mapping, words):
    with pytest.raises(InputError, match=words) as info:
        URSettings.from_dict(mapping, "robots/ur5e.yaml")
    message = str(info.value)
    assert message.startswith("robots/ur5e.yaml: ") and "\n" not in message


def test_translate_words_ur_rtde_errors():
    err = translate(ValueError("The value is not within [0;3]"), "start the linear move")
    assert isinstance(err, SafetyError) and "refused by ur_rtde" in str(err)
    err = translate(RuntimeError("Timeout connecting to UR dashboard server."), "connect")
    assert isinstance(err, LinkLostError)
    err = translate(RuntimeError("ur_rtde: Please enable remote control on the robot!"), "open")
    assert type(err) is DeviceError and "Remote Control on the pendant" in str(err)
    err = translate(RuntimeError("getTCPOffset() function did not\nsucceed!"), "read")
    assert type(err) is DeviceError and str(err) == "read failed: getTCPOffset() function did " \
        "not succeed!"


def test_check_reachable_before_connecting_checks_the_box_only():
    arm = URArm(URSettings(host="127.0.0.251", limits=LIMITS))  # nothing listens there
    assert isinstance(arm, Arm)
    assert arm.check_reachable(T_from_ur_pose(POSE)) is None
    assert "outside the workspace box" in arm.check_reachable(
        translated(T_from_ur_pose(POSE), [0, 0, 0.5]))
    assert "NaN" in arm.check_reachable(np.full((4, 4), np.nan))
    assert not arm.state().connected and arm.link_problem() == "not connected"
    arm.stop()  # never raises for an arm that was never connected
    arm.close()
    with pytest.raises(LinkLostError, match="not connected"):
        arm.read_pose()
