"""Following a started UR move to its end under armcal's own deadline.

:func:`follow` polls the link, the safety bits, the program and the asynchronous-operation status
until the TCP reached the target. It never reports a move as done unless the controller said the
operation ended and the pose read on a fresh link is at the target. On a lost link or a stale
stream it stops the arm through every path still open (:mod:`armcal.drivers.ur.stopping`); on
an expired deadline through the live link first. Both raise
:class:`~armcal.drivers.protocols.MotionLinkLost` carrying the
:class:`~armcal.drivers.protocols.StopReport`. Poses are UR poses (6,), metres and radians;
times are monotonic seconds.
"""

from __future__ import annotations

import math
import time

import numpy as np

from armcal.core.errors import DeviceError, LinkLostError, ProtectiveStopError
from armcal.drivers.protocols import MotionLinkLost
from armcal.drivers.safety import describe_pose
from armcal.drivers.ur.arrival import pose_error, reached
from armcal.drivers.ur.link import URLink
from armcal.drivers.ur.recovery import safety_stop_follows, stop_cause
from armcal.drivers.ur.settings import URSettings
from armcal.drivers.ur.stopping import stop_after_loss, stop_on_link


class _Deadline(Exception):
    def __init__(self, message: str):
        self.message = message


def lost_during(link: URLink, settings: URSettings, kind: str, what: str,
                exc: Exception) -> MotionLinkLost:
    """Stop the arm after ``exc`` (a lost link) during ``what``; the error to raise."""
    link.problem(keep=True)
    link.mark_lost(str(exc), keep=True)
    report = stop_after_loss(link, settings, kind)
    return MotionLinkLost(f"{what}: {exc}; {report.words()}", report)


def follow(link: URLink, settings: URSettings, kind: str, target: np.ndarray, op_before: int,
           t_call: float, deadline_s: float):
    """Wait until the started ``kind`` move to ``target`` ended there; the final sample is read
    by the caller. Raises as the module docstring says."""
    what = f"the {kind} move to {describe_pose(target)}"
    try:
        _poll(link, settings, kind, target, op_before, t_call, deadline_s, what)
    except _Deadline as late:
        report = stop_on_link(link, settings, kind)
        raise MotionLinkLost(f"{late.message}; {report.words()}", report) from None
    except LinkLostError as exc:
        if isinstance(exc, MotionLinkLost):
            raise
        raise lost_during(link, settings, kind,
                          f"link lost during {what} after {time.monotonic() - t_call:.2f} s",
                          exc) from None


def _poll(link: URLink, s: URSettings, kind: str, target, op_before: int, t_call: float,
          deadline_s: float, what: str) -> None:
    poll = min(0.01, 1.0 / s.frequency)
    ended_at = None
    while True:
        problem = link.problem(keep=True)
        if problem is not None:
            raise LinkLostError(problem)
        r, c = link.receive, link.control
        if r.isProtectiveStopped() or r.isEmergencyStopped():
            raise ProtectiveStopError(stop_cause(link, kind, target, time.monotonic() - t_call))
        if not c.isProgramRunning():
            if safety_stop_follows(link, s):
                raise ProtectiveStopError(stop_cause(link, kind, target,
                                                      time.monotonic() - t_call))
            raise DeviceError(f"the control script stopped during {what} (robot mode "
                              f"{r.getRobotMode()}, safety mode {r.getSafetyMode()})")
        status = c.getAsyncOperationProgressEx()
        finished = not status.isAsyncOperationRunning() and status.operationId() != op_before
        actual = r.getActualTCPPose()
        if finished and reached(actual, target, s.position_tolerance, s.orientation_tolerance):
            link.ensure_fresh("read the pose reached")  # the pose above came from live data
            return
        now = time.monotonic()
        if finished:
            ended_at = now if ended_at is None else ended_at
            if now - ended_at > max(0.2, 5.0 / s.frequency):  # receive lag is ~1 cycle
                position, rotation = pose_error(actual, target)
                raise DeviceError(f"{what} ended {position * 1000:.1f} mm / "
                                  f"{math.degrees(rotation):.2f} deg from the target")
        if now - t_call > deadline_s:
            position, _ = pose_error(actual, target)
            raise _Deadline(f"{what} did not finish within {deadline_s:.1f} s "
                            f"({position * 1000:.1f} mm to go)")
        time.sleep(poll)
