"""The protocols the capture engine drives, and the value types they exchange.

Frames and units: poses are ``T_base_tcp`` (4, 4) float64 in metres (design.md section 3);
joint angles radians; speeds m/s (linear) or rad/s (joint); every timestamp is seconds on the
monotonic clock (``time.monotonic()``), so arm and camera times compare directly.

Errors are the :mod:`core.errors` family: :class:`~core.errors.DeviceError` (not reachable,
failed), :class:`~core.errors.LinkLostError` (link dropped or deadline expired),
:class:`~core.errors.SafetyError` (refused or stopped for safety) and
:class:`~core.errors.ProtectiveStopError`, each with the cause in words.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from armcal.core.errors import LinkLostError
from armcal.drivers.settings import MotionLimits

#: UR robot modes (``getRobotMode``), for messages.
ROBOT_MODE_NAMES = {
    -1: "no controller", 0: "disconnected", 1: "confirm safety", 2: "booting",
    3: "power off", 4: "power on", 5: "idle", 6: "backdrive", 7: "running",
    8: "updating firmware",
}
#: UR safety modes (``getSafetyMode``), for messages.
SAFETY_MODE_NAMES = {
    1: "normal", 2: "reduced", 3: "protective stop", 4: "recovery", 5: "safeguard stop",
    6: "system emergency stop", 7: "robot emergency stop", 8: "violation", 9: "fault",
    10: "validate joint id", 11: "undefined", 12: "automatic mode safeguard stop",
    13: "system three position enabling stop",
}
ROBOT_MODE_RUNNING = 7
SAFETY_MODE_NORMAL = 1
SAFETY_MODE_REDUCED = 2


@dataclass(frozen=True)
class ArmState:
    """A snapshot of the arm's mode and safety state.

    Attributes:
        connected: the data link is up.
        robot_mode: UR robot mode code (7 = running).
        safety_mode: UR safety mode code (1 = normal, 3 = protective stop, 7 = robot e-stop).
        protective_stopped, emergency_stopped: stop flags as the controller reports them.
        program_running: the control program (ur_rtde's script) is running.
        remote_control: the controller is in remote control (None when unknown / not asked).
        speed_fraction: the pendant's speed slider (0..1), None when unknown.
    """

    connected: bool
    robot_mode: int
    safety_mode: int
    protective_stopped: bool
    emergency_stopped: bool
    program_running: bool
    remote_control: bool | None = None
    speed_fraction: float | None = None

    def problems(self) -> list[str]:
        """Reasons, in words, why the arm may not move now (empty when ready)."""
        out = []
        if not self.connected:
            return ["not connected"]
        if self.emergency_stopped:
            out.append("emergency stop is engaged")
        if self.protective_stopped:
            out.append("protective stop is active")
        if self.safety_mode not in (SAFETY_MODE_NORMAL, SAFETY_MODE_REDUCED) and not (
                self.emergency_stopped or self.protective_stopped):
            name = SAFETY_MODE_NAMES.get(self.safety_mode, "unknown")
            out.append(f"safety mode is {self.safety_mode} ({name}), expected normal")
        if self.robot_mode != ROBOT_MODE_RUNNING:
            name = ROBOT_MODE_NAMES.get(self.robot_mode, "unknown")
            out.append(f"robot mode is {self.robot_mode} ({name}), expected 7 (running)")
        if not self.program_running:
            out.append("control program is not running")
        if self.remote_control is False:
            out.append("controller is not in remote control mode")
        if self.speed_fraction is not None and self.speed_fraction <= 0.0:
            out.append("speed slider is at 0 %")
        return out

    @property
    def ready(self) -> bool:
        """True when nothing in :meth:`problems` stops a motion."""
        return not self.problems()


@dataclass(frozen=True)
class ArmSample:
    """One reading of the arm.

    Attributes:
        T_base_tcp: (4, 4) tool pose in base as the controller reports it (includes the TCP
            offset set on the controller), metres.
        joints: (6,) joint angles, radians.
        tcp_offset: (6,) active TCP offset on the flange as a UR pose ``[x, y, z, rx, ry, rz]``.
        timestamp: monotonic seconds when the reading was taken.
        tcp_speed: (6,) TCP speed ``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s), when known.
    """

    T_base_tcp: np.ndarray
    joints: np.ndarray
    tcp_offset: np.ndarray
    timestamp: float
    tcp_speed: np.ndarray | None = None


MoveKind = Literal["linear", "joint"]


@runtime_checkable
class Arm(Protocol):
    """A robot arm the capture engine can step through poses.

    Every motion is checked against the arm's :class:`MotionLimits` and its safety state before
    it starts; a refused motion raises :class:`~core.errors.SafetyError` and nothing moves.
    """

    limits: MotionLimits

    def connect(self) -> None:
        """Open the links to the controller. Raises DeviceError with the cause."""

    def close(self) -> None:
        """Stop any motion and close the links. Safe to call twice."""

    def state(self) -> ArmState:
        """Current mode and safety state."""

    def read_pose(self) -> ArmSample:
        """Current TCP pose, joints, TCP offset, with a monotonic timestamp."""

    def move_to(self, T_base_tcp: np.ndarray, *, speed: float, acceleration: float,
                deadline_s: float, kind: MoveKind = "joint") -> ArmSample:
        """Move the TCP to ``T_base_tcp`` (4, 4) and return the pose reached.

        ``speed``/``acceleration`` are TCP (linear) or joint (joint) units. Returns when the
        motion finished; raises LinkLostError (stopping the arm) when ``deadline_s`` seconds pass
        first, ProtectiveStopError on a stop, SafetyError when refused before moving.
        """

    def wait_settled(self, *, dwell_s: float, timeout_s: float,
                     speed_tol: float = 1e-3) -> ArmSample:
        """Wait until the TCP speed stays below ``speed_tol`` (m/s) for ``dwell_s`` seconds.

        Returns the pose read at the end of the dwell; its timestamp is the settle moment.
        """

    def check_reachable(self, T_base_tcp: np.ndarray) -> str | None:
        """None when the arm could move to ``T_base_tcp`` (4, 4) as far as can be told without
        moving (workspace box, safety limits, an IK solution); else the reason, in words.
        Used by the planner; ``move_to`` checks again before it moves."""

    def stop(self) -> None:
        """Decelerate and stop any motion now. Never raises for an idle arm."""

    def set_freedrive(self, enabled: bool) -> None:
        """Enter or leave freedrive (teach) mode so the user can guide the arm by hand."""

    def recover_protective_stop(self) -> None:
        """Unlock a protective stop and restart the control program.

        Callers must have asked the user first; this never asks and never runs on its own.
        """


@dataclass(frozen=True)
class Frame:
    """One camera frame.

    Attributes:
        image: (H, W) uint8 grey or (H, W, 3) uint8 BGR.
        timestamp: monotonic seconds of the frame (buffer timestamp: start of readout/exposure).
        sequence: the device's frame counter when known, else a running count.
    """

    image: np.ndarray
    timestamp: float
    sequence: int = -1


@dataclass(frozen=True)
class CameraReport:
    """Camera settings as read back from the device after opening.

    Attributes:
        values: property name -> value read back (``fourcc`` as a 4-letter string).
        warnings: one line per property whose read-back differs from what was asked.
    """

    values: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


@runtime_checkable
class Camera(Protocol):
    """A camera that can guarantee a frame newer than a given moment."""

    def open(self) -> CameraReport:
        """Open the device and apply the configured settings; report what was read back."""

    def grab_after(self, t_monotonic: float, *, timeout_s: float) -> Frame:
        """Return a frame whose timestamp is later than ``t_monotonic``.

        Stale buffered frames are discarded. Raises LinkLostError when none arrives in
        ``timeout_s`` seconds (after one reopen attempt if the device dropped).
        """

    def close(self) -> None:
        """Release the device. Safe to call twice."""


@dataclass(frozen=True)
class StopReport:
    """How an arm was stopped after its link was lost (or a deadline passed) during a motion.

    Attributes:
        sent: each path that took the stop, in words with when (``dashboard 'stop' after
            0.02 s``), in the order tried.
        failed: each path that could not take it, with why.
        confirmed: the arm was seen at rest afterwards.
        evidence: how it was seen at rest, or why that could not be seen.
    """

    sent: tuple[str, ...]
    failed: tuple[str, ...]
    confirmed: bool
    evidence: str

    def words(self) -> str:
        """One clause for messages: the paths used and whether the arm is confirmed stopped."""
        if self.sent:
            head = "stop sent via " + ", ".join(self.sent)
            if self.failed:
                head += " (not via " + "; ".join(self.failed) + ")"
        else:
            head = "no stop could be sent (" + "; ".join(self.failed) + ")"
        if self.confirmed:
            return f"{head}; arm confirmed stopped ({self.evidence})"
        return (f"{head}; the arm is NOT confirmed stopped ({self.evidence}): check it at the "
                "pendant")


class MotionLinkLost(LinkLostError):
    """The link was lost (or a deadline passed) during a motion; ``stop`` says how the arm was
    stopped. The motion is not done."""

    def __init__(self, message: str, stop: StopReport):
        super().__init__(message)
        self.stop = stop


@runtime_checkable
class ControllerReport(Protocol):
    """What a controller says about itself before anything is opened (``InspectableArm``)."""

    def words(self) -> str:
        """One line for people (modes and states as the controller names them)."""

    def blocking(self, need_remote: bool = True) -> str | None:
        """The first state that stops the arm from being driven, in words, or None."""


@runtime_checkable
class InspectableArm(Protocol):
    """An arm that can be looked at without driving it (``armcal check``): its controller's
    state read without opening a control link, and a close that sends no motion command."""

    def preflight(self) -> ControllerReport:
        """Read the controller's state, bounded; DeviceError when it does not answer."""

    def release(self) -> None:
        """Close every link without sending any motion command. Safe to call twice."""
