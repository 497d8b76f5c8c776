"""Universal Robots arm over ur_rtde: :class:`URArm` implements :class:`drivers.protocols.Arm`.

Frames and units: targets and samples are ``T_base_tcp`` (4, 4) in metres, the pose of the
active TCP in the robot base frame as the controller reports it (``getActualTCPPose``, which
includes the TCP offset); UR poses ``[x, y, z, rx, ry, rz]`` are converted only here. Speeds are
m/s (linear moves) or rad/s (joint moves); times are ``time.monotonic()`` seconds.

Every move is checked before anything is sent (:mod:`armcal.drivers.safety`, with ur_rtde's own
ceilings, then the controller's ``isPoseWithinSafetyLimits`` and
``getInverseKinematicsHasSolution``), started
asynchronously (``moveL`` / ``moveJ_IK`` with ``asynchronous=True``) and followed under our own
deadline (:mod:`armcal.drivers.ur.motion`): a synchronous move on a dead link hangs for ever. Link
health is the receive interface's data timestamp advancing plus both ``isConnected()``; a link
lost or stale during a motion stops the arm through every path still open
(:mod:`armcal.drivers.ur.stopping`). Connecting is bounded whatever the controller does, and
ur_rtde runs in a child process it cannot freeze; see :mod:`armcal.drivers.ur.link`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from armcal.core.errors import DeviceError, LinkLostError, ProtectiveStopError, SafetyError
from armcal.core.transforms import T_from_ur_pose
from armcal.drivers.protocols import ArmSample, ArmState, MotionLinkLost, MoveKind
from armcal.drivers.safety import (
    check_motion,
    check_state,
    check_target,
    check_vector,
    describe_pose,
)
from armcal.drivers.settings import MotionLimits
from armcal.drivers.ur.dashboard import ControllerStatus
from armcal.drivers.ur.link import URLink
from armcal.drivers.ur.motion import follow, lost_during
from armcal.drivers.ur.recovery import (
    recover_protective_stop,
    safety_stop_follows,
    stop_cause,
    wait_quiet,
)
from armcal.drivers.ur.settings import UR_RTDE_HARD_LIMITS, URSettings
from armcal.drivers.ur.stopping import stop_after_loss, stop_on_link

__all__ = ["URArm", "URSettings"]


def _vector(values, n: int, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise DeviceError(f"the controller returned {arr.size} values for {what}, expected "
                          f"{n} finite numbers")
    return arr


class URArm:
    """A UR arm driven through ur_rtde's control, receive and dashboard clients.

    Not thread-safe (nor is ur_rtde): one caller at a time. ``reconnect()`` is the way back
    after a LinkLostError; ``recover_protective_stop()`` after a ProtectiveStopError.

    Attributes:
        settings: the validated :class:`~drivers.ur.settings.URSettings`.
        limits: motion limits every move is checked against (``settings.limits``).
    """

    def __init__(self, settings: URSettings):
        self.settings = settings
        self.limits: MotionLimits = settings.limits
        self._link = URLink(settings)
        self._kind: MoveKind = "joint"
        self._tcp_offset = np.zeros(6)

    def __enter__(self) -> URArm:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- links -------------------------------------------------------------------------------
    def connect(self) -> None:
        """Open the links and start the control script, bounded whatever the controller does.

        First the dashboard (robot mode, safety status, program state, remote control) and an
        RTDE handshake of armcal's own with fresh data; a blocking state is named (e-stop,
        protective stop, power off, no remote control) and nothing is uploaded. Raises
        DeviceError (ProtectiveStopError for a safety stop, LinkLostError when unreachable or
        frozen) with the cause in words; see :mod:`armcal.drivers.ur.link`.
        """
        if self._link.control is not None and self._link.lost is None:
            return
        self._link.open()
        self._refresh_tcp_offset()

    def preflight(self) -> ControllerStatus:
        """Read the controller's state (dashboard) and prove the RTDE stream and script port
        answer, bounded, without building any ur_rtde client or sending anything that moves or
        starts a program. ``status.blocking()`` names the first blocking state."""
        return self._link.preflight()

    def close(self) -> None:
        """Stop any motion, stop the control script and close the links. Safe to call twice."""
        link = self._link
        if link.control is not None and link.problem() is None:
            try:
                self.stop()
            except DeviceError:
                pass  # closing anyway; the arm was idle or the link just failed
        link.close(stop_script=True)

    def release(self) -> None:
        """Close the links without any motion command (for read-only use such as ``armcal
        check``): the control script is ended (``stopScript``), nothing else is sent."""
        self._link.close(stop_script=True)

    def link_problem(self) -> str | None:
        """Why the link is unusable (dropped, stale data, timed-out call), or None when up."""
        return self._link.problem()

    def reconnect(self, force: bool = False) -> bool:
        """Re-open every link when it dropped (or when ``force``); True when it reconnected.

        Tries ``settings.reconnect_attempts`` times, ``reconnect_backoff_s`` apart, then raises
        LinkLostError with the last cause. A live link is left alone (returns False).
        """
        if not force and self.link_problem() is None:
            try:
                self._link.ensure_fresh("check the link")
                return False
            except LinkLostError:
                pass
        s, last = self.settings, None
        for attempt in range(1, s.reconnect_attempts + 1):
            self._link.close(stop_script=False, final=False)
            try:
                self._link.open()
                self._refresh_tcp_offset()
                return True
            except LinkLostError as exc:
                last = exc
            if attempt < s.reconnect_attempts:
                time.sleep(s.reconnect_backoff_s)
        raise LinkLostError(f"could not reconnect to {s.host} after {s.reconnect_attempts} "
                            f"attempts: {last}")

    # -- state -------------------------------------------------------------------------------
    def state(self) -> ArmState:
        """Current mode and safety state (``connected=False`` when the link is down)."""
        link = self._link
        down = ArmState(connected=False, robot_mode=0, safety_mode=0, protective_stopped=False,
                        emergency_stopped=False, program_running=False)
        if self.link_problem() is not None:
            return down
        r, c = link.receive, link.control
        try:
            remote = link.remote_control() if self.settings.check_remote_control else None
            return ArmState(connected=True, robot_mode=int(r.getRobotMode()),
                            safety_mode=int(r.getSafetyMode()),
                            protective_stopped=bool(r.isProtectiveStopped()),
                            emergency_stopped=bool(r.isEmergencyStopped()),
                            program_running=bool(c.isProgramRunning()), remote_control=remote,
                            speed_fraction=float(r.getTargetSpeedFraction()))
        except LinkLostError:
            return down

    def read_pose(self) -> ArmSample:
        """Current TCP pose, joints, TCP speed and TCP offset, timestamped on read.

        The TCP offset is read from the controller with every sample while the control script
        runs (it can change at the pendant); during a stop the last value read is reported.
        """
        self._link.ensure_fresh("read the arm pose")
        return self._sample()

    def _refresh_tcp_offset(self) -> None:
        """Read the active TCP offset; during a stop (no script to answer) keep the last one."""
        link = self._link
        if link.control is None or not link.control.isProgramRunning():
            return
        try:
            offset = link.command("read the TCP offset", link.control.getTCPOffset)
        except LinkLostError:
            raise
        except DeviceError:
            if self.state().problems():
                return  # stopped meanwhile: state() reports why
            raise
        self._tcp_offset = _vector(offset, 6, "the TCP offset")

    def _sample(self) -> ArmSample:
        r = self._link.receive
        pose = _vector(r.getActualTCPPose(), 6, "the TCP pose")
        joints = _vector(r.getActualQ(), 6, "the joint angles")
        speed = _vector(r.getActualTCPSpeed(), 6, "the TCP speed")
        stamp = time.monotonic()
        self._refresh_tcp_offset()
        return ArmSample(T_base_tcp=T_from_ur_pose(pose), joints=joints,
                         tcp_offset=self._tcp_offset.copy(), timestamp=stamp, tcp_speed=speed)

    # -- motion ------------------------------------------------------------------------------
    def move_to(self, T_base_tcp: np.ndarray, *, speed: float, acceleration: float,
                deadline_s: float, kind: MoveKind = "joint") -> ArmSample:
        """Move the TCP to ``T_base_tcp`` (4, 4, metres) and return the pose reached.

        ``kind`` "linear" uses ``moveL`` (speed m/s, acceleration m/s^2); "joint" uses
        ``moveJ_IK`` (rad/s, rad/s^2 of the leading joint). Refusals raise SafetyError before
        anything is sent; a protective/emergency stop raises ProtectiveStopError; when
        ``deadline_s`` passes (or the link drops) it stops the arm if it still can and raises
        LinkLostError.
        """
        t_call = time.monotonic()
        target = check_target(T_base_tcp, self.limits)
        check_motion(speed, acceleration, kind, self.limits, UR_RTDE_HARD_LIMITS)
        if not (isinstance(deadline_s, (int, float)) and math.isfinite(deadline_s)
                and deadline_s > 0):
            raise SafetyError(f"refused move: deadline_s must be a positive number of seconds, "
                              f"got {deadline_s!r}")
        link = self._link
        link.ensure_fresh("move")
        check_state(self.state())
        pose6 = check_vector(target, 6, "target pose")
        q_now = check_vector(link.receive.getActualQ(), 6, "current joint angles")
        c = link.control

        def bound() -> float:
            left = deadline_s - (time.monotonic() - t_call)
            if left <= 0:
                raise LinkLostError(f"move to {describe_pose(target)}: deadline of "
                                    f"{deadline_s:.1f} s passed before the move started")
            return min(self.settings.command_timeout_s, left)

        reason = self._refusal(pose6, q_now, bound)
        if reason is not None:
            raise SafetyError(reason)
        op_before = c.getAsyncOperationProgressEx().operationId()
        start = c.moveL if kind == "linear" else c.moveJ_IK
        self._kind = kind
        try:  # from here on the arm may be moving: a lost link must stop it
            accepted = link.command(f"start the {kind} move", start, pose6, float(speed),
                                    float(acceleration), True, timeout=bound())
        except LinkLostError as exc:
            raise lost_during(link, self.settings, kind, f"starting the {kind} move to "
                              f"{describe_pose(target)}", exc) from None
        if not accepted:
            self._raise_refused(kind, target)
        follow(link, self.settings, kind, target, op_before, t_call, deadline_s)
        return self._sample()

    def check_reachable(self, T_base_tcp: np.ndarray) -> str | None:
        """None when ``T_base_tcp`` (4, 4) passes every check short of moving, else why.

        Checks the workspace box and, while connected, the controller's
        ``isPoseWithinSafetyLimits`` and ``getInverseKinematicsHasSolution`` (the planner may
        ask before connecting: then only the box). ``move_to`` checks again before it moves.
        Link and safety-stop problems raise (LinkLostError, ProtectiveStopError) instead.
        """
        try:
            target = check_target(T_base_tcp, self.limits)
        except SafetyError as exc:
            return str(exc)
        link = self._link
        if link.problem() is not None:
            return None
        q_now = check_vector(link.receive.getActualQ(), 6, "current joint angles")
        return self._refusal(check_vector(target, 6, "target pose"), q_now,
                             lambda: self.settings.command_timeout_s)

    def _refusal(self, pose6: list[float], q_now: list[float], bound) -> str | None:
        """The controller's reason to refuse the UR pose ``pose6``, or None when it accepts."""
        link = self._link
        if not link.command("check the target against the safety limits",
                            link.control.isPoseWithinSafetyLimits, pose6, timeout=bound()):
            self._explain_false("check the target against the safety limits")
            return (f"refused target {describe_pose(pose6)}: outside the controller's safety "
                    "limits (planes, orientation or reach)")
        if not link.command("check the target has an IK solution",
                            link.control.getInverseKinematicsHasSolution, pose6, q_now,
                            timeout=bound()):
            self._explain_false("check the target has an IK solution")
            return (f"refused target {describe_pose(pose6)}: no inverse kinematics solution "
                    "(unreachable)")
        return None

    def _explain_false(self, what: str) -> None:
        """A check returned False: raise instead if that came from a stop, not from the answer.

        ur_rtde returns False, not an error, when the command could not run (program stopped,
        protective or emergency stop).
        """
        link = self._link
        if link.control is not None and not link.control.isProgramRunning():
            if safety_stop_follows(link, self.settings):
                check_state(self.state())  # raises ProtectiveStopError with the words
            raise DeviceError(f"{what}: the control script is not running on "
                              f"{self.settings.host}; {'; '.join(self.state().problems())}")
        check_state(self.state())

    def _raise_refused(self, kind: str, target: np.ndarray) -> None:
        state = self.state()
        if not state.connected:
            raise LinkLostError(f"the {kind} move to {describe_pose(target)} was not accepted: "
                                f"link down ({self._link.lost})")
        if state.protective_stopped or state.emergency_stopped:
            raise ProtectiveStopError(stop_cause(self._link, kind, target, None))
        why = "; ".join(state.problems()) or "no reason given"
        raise DeviceError(f"the controller refused the {kind} move to {describe_pose(target)}: "
                          f"{why}")

    def wait_settled(self, *, dwell_s: float, timeout_s: float,
                     speed_tol: float = 1e-3) -> ArmSample:
        """Wait until the TCP speed stays below ``speed_tol`` (m/s) for ``dwell_s`` seconds.

        The dwell is measured on the controller's data timestamps, one check per new data
        package (the angular speed must also stay below ``settings.settle_angular_tol`` rad/s).
        Returns the pose read at the end of the dwell; DeviceError after ``timeout_s``. A link
        lost meanwhile stops the arm as during a move (MotionLinkLost).
        """
        try:
            wait_quiet(self._link, self.settings, dwell_s, timeout_s, speed_tol)
        except LinkLostError as exc:
            if not self._link.opened:
                raise
            raise lost_during(self._link, self.settings, self._kind,
                              "waiting for the arm to settle", exc) from None
        return self._sample()

    def stop(self) -> None:
        """Decelerate and stop any motion now (stopJ after joint moves, stopL after linear).

        Does nothing while never connected, or while the control script is not running (a
        stopped program moves nothing). On a lost link it stops through the paths still open
        (dashboard, script port) and raises MotionLinkLost only when none took the stop.
        """
        link = self._link
        if link.problem() is not None:
            if not link.opened:
                return  # never connected, or closed: nothing of ours can be moving
            report = stop_after_loss(link, self.settings, self._kind)
            if not report.sent:
                raise MotionLinkLost(f"cannot stop the arm: link down ({link.lost}); "
                                     f"{report.words()}", report)
            return
        if not link.control.isProgramRunning():
            return
        report = stop_on_link(link, self.settings, self._kind)
        if not report.sent:
            raise MotionLinkLost(f"cannot stop the arm: {report.words()}", report)

    def set_freedrive(self, enabled: bool) -> None:
        """Enter (``teachMode``) or leave (``endTeachMode``) freedrive."""
        link = self._link
        link.ensure_fresh("enter freedrive" if enabled else "leave freedrive")
        if enabled:
            check_state(self.state())
            ok = link.command("enter freedrive (teachMode)", link.control.teachMode)
        else:
            ok = link.command("leave freedrive (endTeachMode)", link.control.endTeachMode)
        if not ok:
            raise DeviceError(f"the controller refused to {'enter' if enabled else 'leave'} "
                              f"freedrive: {'; '.join(self.state().problems()) or 'no reason'}")

    def recover_protective_stop(self) -> None:
        """Unlock a protective stop (dashboard), then re-upload and restart the control script.

        Callers must have asked the user first; this never asks and never runs on its own.
        PolyScope refuses the unlock for 5 s after the stop: it is retried for
        ``settings.unlock_timeout_s``. An emergency stop cannot be recovered here (SafetyError).
        """
        recover_protective_stop(self._link, self.settings)
        self._refresh_tcp_offset()
