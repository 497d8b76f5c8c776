"""Settings of the Universal Robots adapter (:mod:`drivers.ur`), validated once.

:class:`URSettings` is a config section (:class:`~armcal.drivers.arm_section.ArmSection`): the
cell config's ``robot.ur`` (with ``limits`` and the settle values filled in from ``robot.limits``
and ``robot.settle``), or a mapping read by :meth:`URSettings.from_dict`. Every bad value raises
:class:`~armcal.core.errors.InputError` naming the file (``where``) and the key. Units: seconds,
Hz, metres, radians (limits: m/s, m/s^2, rad/s, rad/s^2).
"""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from pydantic import Field, field_validator, model_validator

from armcal.core.config import BadValue, Problem, parse
from armcal.drivers.arm_section import ArmSection, RobotValues
from armcal.drivers.safety import LIMIT_UNITS, HardLimits
from armcal.drivers.settings import MotionLimits, SettleSettings

#: ur_rtde's own hard limits (rtde_control_interface.h); larger values raise ValueError there.
UR_RTDE_HARD_LIMITS = HardLimits(max_speed=3.0, max_acceleration=150.0, max_joint_speed=3.14,
                                 max_joint_acceleration=40.0)


def _default_limits() -> MotionLimits:
    return MotionLimits(workspace_min=np.array([-0.8, -0.8, 0.0]),
                        workspace_max=np.array([0.8, 0.8, 0.9]))


#: The settle defaults are robot.settle's (declared once, in SettleSettings).
_SETTLE = SettleSettings()

_Positive = Annotated[float, Field(gt=0)]


def check_hard_limits(limits: MotionLimits, prefix: str = "limits.") -> MotionLimits:
    """``limits`` unchanged when ur_rtde accepts them; Problem at ``{prefix}<name>`` (e.g.
    ``limits.max_speed``) otherwise."""
    for name, unit in LIMIT_UNITS.items():
        value, hard = getattr(limits, name), getattr(UR_RTDE_HARD_LIMITS, name)
        if value > hard:
            raise Problem(f"= {value} {unit} exceeds ur_rtde's hard limit {hard} {unit}",
                          key=f"{prefix}{name}")
    return limits


class URSettings(ArmSection):
    """How to reach and drive one UR controller (the cell config's ``robot.ur``).

    Attributes:
        host: controller address (IP or name).
        frequency: RTDE update rate requested for both interfaces, Hz (125 suits CB3 and e-Series).
        limits: workspace box (base frame, m) and speed/acceleration limits every move must obey.
        settle_dwell_s: how long the TCP speed must stay below ``settle_speed_tol`` to count as
            settled, s.
        settle_speed_tol: TCP linear speed threshold for "settled", m/s.
        settle_angular_tol: TCP angular speed threshold for "settled", rad/s.
        settle_timeout_s: default time allowed to settle, s.
        move_deadline_s: default deadline for one move, s (callers may pass their own).
        command_timeout_s: bound on every ur_rtde command call (a round trip to the script), s.
        getter_timeout_s: bound on reading ur_rtde's cached state (a request to the ur_rtde host
            process, normally well under a millisecond), s.
        connect_timeout_s: bound on opening each ur_rtde interface (in the host process), s.
        handshake_timeout_s: bound on each of armcal's own checks before ur_rtde is built (a
            dashboard exchange, the RTDE handshake with fresh data, the script port), s.
        stale_after_s: receive data older than this means the link is lost, s.
        program_start_timeout_s: time allowed for the control script to start running, s.
        unlock_timeout_s: time allowed for the dashboard to accept "unlock protective stop"
            (PolyScope refuses it for 5 s after the stop), s.
        position_tolerance: a move has arrived when the TCP is this close to the target, m.
        orientation_tolerance: ... and its orientation this close, rad.
        stop_deceleration_linear: deceleration of stopL, m/s^2.
        stop_deceleration_joint: deceleration of stopJ, rad/s^2.
        upload_script: let ur_rtde upload its control script (else one must already run, e.g.
            from the ExternalControl URCap program).
        check_remote_control: refuse to connect (and to move) while the controller is not in
            remote control (asked on PolyScope 5.6+ only).
        reconnect_attempts: how many times :meth:`URArm.reconnect` tries before giving up.
        reconnect_backoff_s: pause between reconnect attempts, s.
        stop_retry_s: after the link is lost during a motion, how long to keep trying to stop
            the arm through the paths still open (dashboard ``stop``, the script port), s.
        stop_confirm_timeout_s: then how long to watch a fresh RTDE stream for the arm at
            rest, s.
    """

    set_elsewhere = {"limits": "robot.limits", "settle_dwell_s": "robot.settle.dwell_s",
                     "settle_speed_tol": "robot.settle.speed_tol",
                     "settle_timeout_s": "robot.settle.timeout_s"}

    host: Annotated[str, Field(min_length=1)] = Field(description="the controller's address")
    frequency: _Positive = 125.0
    limits: MotionLimits = Field(default_factory=_default_limits)
    settle_dwell_s: _Positive = _SETTLE.dwell_s
    settle_speed_tol: _Positive = _SETTLE.speed_tol
    settle_angular_tol: _Positive = 5e-3
    settle_timeout_s: _Positive = _SETTLE.timeout_s
    move_deadline_s: _Positive = 30.0
    command_timeout_s: _Positive = 5.0
    getter_timeout_s: _Positive = 2.0
    connect_timeout_s: _Positive = 15.0
    handshake_timeout_s: _Positive = 3.0
    stale_after_s: _Positive = 1.0
    program_start_timeout_s: _Positive = 10.0
    unlock_timeout_s: _Positive = 7.0
    position_tolerance: _Positive = 1e-3
    orientation_tolerance: _Positive = 5e-3
    stop_deceleration_linear: _Positive = 2.0
    stop_deceleration_joint: _Positive = 3.0
    upload_script: bool = True
    check_remote_control: bool = True
    reconnect_attempts: Annotated[int, Field(ge=1)] = 3
    reconnect_backoff_s: _Positive = 1.0
    stop_retry_s: _Positive = 3.0
    stop_confirm_timeout_s: _Positive = 2.0

    @field_validator("host", mode="before")
    @classmethod
    def _strip_host(cls, value: Any) -> Any:
        if isinstance(value, str) and not value.strip():
            raise BadValue("a non-empty string")
        return value.strip() if isinstance(value, str) else value

    @model_validator(mode="after")
    def _within_ur_rtde_limits(self) -> URSettings:
        check_hard_limits(self.limits)
        return self

    @classmethod
    def values_from_robot(cls, robot: RobotValues) -> dict[str, Any] | None:
        """``robot.limits`` and ``robot.settle``'s values (None when either is unknown)."""
        if robot.limits is None or robot.settle is None:
            return None
        return {"limits": robot.limits, "settle_dwell_s": robot.settle.dwell_s,
                "settle_speed_tol": robot.settle.speed_tol,
                "settle_timeout_s": robot.settle.timeout_s}

    @classmethod
    def check_robot_limits(cls, limits: MotionLimits) -> MotionLimits:
        """``robot.limits`` within ur_rtde's hard limits (Problem at ``max_speed`` etc.)."""
        return check_hard_limits(limits, "")

    @classmethod
    def from_dict(cls, mapping: Any, where: str) -> URSettings:
        """Settings from a config mapping; InputError names ``where`` and the bad key.

        ``mapping`` holds the attribute names above; ``limits`` is a mapping with
        ``workspace_min``/``workspace_max`` (3 numbers, m) and optional ``max_speed``,
        ``max_acceleration``, ``max_joint_speed``, ``max_joint_acceleration``.
        """
        return parse(cls, mapping, where)
