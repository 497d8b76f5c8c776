"""Waiting on the UR arm: safety stops (their cause, recovery from a protective stop), settling.

Poses are UR poses ``[x, y, z, rx, ry, rz]`` (m, rad); messages report millimetres and degrees.
"""

from __future__ import annotations

import math
import time

import numpy as np

from armcal.core.errors import DeviceError, LinkLostError, ProtectiveStopError, SafetyError
from armcal.drivers.protocols import SAFETY_MODE_NAMES
from armcal.drivers.safety import describe_pose
from armcal.drivers.ur.arrival import pose_error
from armcal.drivers.ur.link import URLink
from armcal.drivers.ur.settings import URSettings


def safety_stop_follows(link: URLink, settings: URSettings) -> bool:
    """After the control script stopped: does the receive side report a safety stop?

    The control and receive interfaces use two RTDE connections that are not in step (a cycle
    or more apart), so the stop bits may arrive a few packages after the program state.
    """
    r = link.receive
    until = time.monotonic() + max(0.2, 10.0 / settings.frequency)
    while time.monotonic() < until:
        if r.isProtectiveStopped() or r.isEmergencyStopped():
            return True
        time.sleep(0.5 / settings.frequency)
    return False


def stop_cause(link: URLink, kind: str, target: np.ndarray, elapsed: float | None) -> str:
    """One line on a protective/emergency stop during a move to ``target`` (UR pose, 6)."""
    r = link.receive
    mode = int(r.getSafetyMode())
    position, _ = pose_error(r.getActualTCPPose(), target)
    what = "emergency stop" if r.isEmergencyStopped() else "protective stop"
    when = f" after {elapsed:.2f} s" if elapsed is not None else ""
    try:
        said = f"; dashboard: {link.ask('safetystatus', timeout=2.0)!r}"
    except DeviceError:
        said = ""
    return (f"{what} during the {kind} move to {describe_pose(target)}{when}, "
            f"{position * 1000:.1f} mm from the target: safety mode {mode} "
            f"({SAFETY_MODE_NAMES.get(mode, 'unknown')}){said}; inspect the cause, then call "
            "recover_protective_stop()")


def recover_protective_stop(link: URLink, settings: URSettings) -> None:
    """Unlock a protective stop (dashboard), re-upload the control script, wait until it runs.

    PolyScope refuses the unlock for 5 s after the stop, so it is retried for
    ``settings.unlock_timeout_s``. An emergency stop cannot be recovered here (SafetyError).
    """
    link.ensure_fresh("recover from a protective stop")
    r, c, s = link.receive, link.control, settings
    if r.isEmergencyStopped():
        raise SafetyError("the emergency stop is engaged: release it and power the arm on at the "
                          "pendant; recover_protective_stop() cannot do that")
    if r.isProtectiveStopped():
        link.ask("close safety popup")
        deadline = time.monotonic() + s.unlock_timeout_s
        while True:
            reply = link.ask("unlock protective stop")  # LinkLostError when it does not answer
            if reply.lower().startswith("protective stop releasing"):
                break
            if time.monotonic() > deadline:
                raise SafetyError(f"the controller refused to unlock the protective stop for "
                                  f"{s.unlock_timeout_s:.1f} s: {reply!r}")
            time.sleep(0.5)
        deadline = time.monotonic() + s.command_timeout_s
        while r.isProtectiveStopped():
            if time.monotonic() > deadline:
                raise SafetyError("the protective stop was unlocked but is still reported after "
                                  f"{s.command_timeout_s:.1f} s")
            time.sleep(0.02)
    if not c.isProgramRunning():
        if not link.call("re-upload the control script", c.reuploadScript):
            raise DeviceError("the controller did not accept the re-uploaded control script")
        link.wait_program(s.program_start_timeout_s, "restart the control script")


def wait_quiet(link: URLink, settings: URSettings, dwell_s: float, timeout_s: float,
               speed_tol: float) -> None:
    """Return once the TCP speed stayed below ``speed_tol`` m/s for ``dwell_s`` seconds.

    The dwell is measured on the controller's data timestamps, one check per new data package
    (the receive interface can lag a cycle); the angular speed must stay below
    ``settings.settle_angular_tol`` rad/s too. DeviceError after ``timeout_s``.
    """
    for name, value in (("dwell_s", dwell_s), ("timeout_s", timeout_s), ("speed_tol", speed_tol)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise SafetyError(f"wait_settled: {name} must be positive, got {value!r}")
    link.ensure_fresh("wait for the arm to settle")
    t_end = time.monotonic() + timeout_s
    quiet_since, last_ts, linear = None, None, float("nan")
    while True:
        problem = link.problem()
        if problem is not None:
            raise LinkLostError(f"link lost while waiting for the arm to settle: {problem}")
        r = link.receive
        if r.isProtectiveStopped() or r.isEmergencyStopped():
            raise ProtectiveStopError("protective or emergency stop while waiting for the arm to "
                                      f"settle (safety mode {r.getSafetyMode()})")
        ts = r.getTimestamp()
        if ts != last_ts:
            last_ts = ts
            v = np.asarray(r.getActualTCPSpeed(), dtype=float)
            linear, angular = float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))
            if linear < speed_tol and angular < settings.settle_angular_tol:
                quiet_since = ts if quiet_since is None else quiet_since
                if ts - quiet_since >= dwell_s:
                    return
            else:
                quiet_since = None
        if time.monotonic() > t_end:
            raise DeviceError(f"the arm did not settle within {timeout_s:.1f} s: TCP speed "
                              f"{linear * 1000:.1f} mm/s (limit {speed_tol * 1000:.1f} mm/s for "
                              f"{dwell_s:.2f} s)")
        time.sleep(0.5 / settings.frequency)
