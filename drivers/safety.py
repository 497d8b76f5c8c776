"""Pre-move checks every arm driver applies, on pure inputs (no controller needed).

The simulated arm and the UR adapter refuse the same things with the same words: a target that
is not a finite rigid ``T_base_tcp`` or lies outside the workspace box, a speed or acceleration
that is not finite and positive or exceeds the configured limits (and a driver's own ceilings,
:class:`HardLimits`), a vector of the wrong length or with NaN, and any arm state that is not
ready. Every function raises :class:`~armcal.core.errors.SafetyError` (or its subclass
:class:`~armcal.core.errors.ProtectiveStopError`, or LinkLostError when not connected) with a
one-line reason, and the caller sends nothing when one fails.

Poses are ``T_base_tcp`` (4, 4) in metres (base frame) or UR poses ``[x, y, z, rx, ry, rz]``
(m, rotation vector in rad); messages report millimetres and degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from armcal.core.errors import InputError, LinkLostError, ProtectiveStopError, SafetyError
from armcal.core.transforms import check_rigid, ur_pose_of
from armcal.drivers.protocols import ArmState
from armcal.drivers.settings import MotionLimits

#: The unit of each speed and acceleration limit (the fields of MotionLimits and HardLimits).
LIMIT_UNITS = {"max_speed": "m/s", "max_acceleration": "m/s^2", "max_joint_speed": "rad/s",
               "max_joint_acceleration": "rad/s^2"}


@dataclass(frozen=True)
class HardLimits:
    """A driver's own ceilings, above which no configured :class:`MotionLimits` can lift a move
    (for ur_rtde: the values beyond which its calls raise ValueError).

    Attributes:
        max_speed: TCP linear speed, m/s.
        max_acceleration: TCP linear acceleration, m/s^2.
        max_joint_speed: joint speed, rad/s.
        max_joint_acceleration: joint acceleration, rad/s^2.
    """

    max_speed: float
    max_acceleration: float
    max_joint_speed: float
    max_joint_acceleration: float


def describe_pose(pose6) -> str:
    """``[x, y, z] mm, rotvec [rx, ry, rz] deg`` text of a UR pose (6,) for messages."""
    p = np.asarray(pose6, dtype=float).reshape(-1)
    if p.shape != (6,):
        return f"<{p.size} values>"
    xyz = ", ".join(f"{v * 1000:.1f}" for v in p[:3])
    rot = ", ".join(f"{math.degrees(v):.1f}" for v in p[3:])
    return f"[{xyz}] mm, rotvec [{rot}] deg"


def check_target(T_base_tcp, limits: MotionLimits) -> np.ndarray:
    """Check a commanded TCP target and return it as a UR pose (6,) (m, rotation vector rad).

    Refuses a target that is not a finite (4, 4) rigid transform or whose position lies outside
    the workspace box of ``limits`` (base frame, metres).
    """
    T = np.asarray(T_base_tcp, dtype=float)
    if T.shape != (4, 4):
        raise SafetyError(f"refused target: expected a 4x4 T_base_tcp, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise SafetyError("refused target: T_base_tcp contains NaN or infinity")
    try:
        check_rigid(T, "target T_base_tcp")
    except InputError as exc:
        raise SafetyError(f"refused {exc}") from exc
    pose = ur_pose_of(T)
    if not limits.contains(T):
        lo = ", ".join(f"{v * 1000:.0f}" for v in limits.workspace_min)
        hi = ", ".join(f"{v * 1000:.0f}" for v in limits.workspace_max)
        raise SafetyError(f"refused target {describe_pose(pose)}: outside the workspace box "
                          f"[{lo}] .. [{hi}] mm")
    return pose


def check_vector(values, n: int, what: str) -> list[float]:
    """Return ``values`` as a list of ``n`` finite floats, else SafetyError naming ``what``.

    ur_rtde does not check vector lengths (a 5-element q makes a malformed package), so every
    vector is checked before it is sent.
    """
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise SafetyError(f"refused {what}: expected {n} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise SafetyError(f"refused {what}: contains NaN or infinity")
    return [float(v) for v in arr]


def check_motion(speed: float, acceleration: float, kind: str, limits: MotionLimits,
                 hard: HardLimits | None = None) -> None:
    """Refuse a speed/acceleration that is not finite and positive or exceeds the limits.

    ``kind`` "linear": TCP m/s and m/s^2 against ``max_speed``/``max_acceleration``;
    "joint": rad/s and rad/s^2 against ``max_joint_speed``/``max_joint_acceleration``; both
    also against the driver's ceilings ``hard`` when given (the lower of the two is the limit).
    """
    if kind == "linear":
        table = (("speed", speed, "max_speed"), ("acceleration", acceleration, "max_acceleration"))
    elif kind == "joint":
        table = (("joint speed", speed, "max_joint_speed"),
                 ("joint acceleration", acceleration, "max_joint_acceleration"))
    else:
        raise SafetyError(f"refused move: kind must be 'linear' or 'joint', got {kind!r}")
    for name, value, field in table:
        limit, unit = getattr(limits, field), LIMIT_UNITS[field]
        if hard is not None:
            limit = min(limit, getattr(hard, field))
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise SafetyError(f"refused move: {name} {value!r} is not a number") from None
        if not math.isfinite(v) or v <= 0:
            raise SafetyError(f"refused move: {name} must be finite and positive, got {v!r}")
        if v > limit:
            raise SafetyError(f"refused move: {name} {v:g} {unit} exceeds the limit "
                              f"{limit:g} {unit}")


def check_state(state: ArmState) -> None:
    """Refuse to move unless ``state`` is ready.

    Raises LinkLostError when not connected, ProtectiveStopError on a protective or emergency
    stop, SafetyError for any other problem (robot mode, program, remote control, slider).
    """
    problems = state.problems()
    if not problems:
        return
    if not state.connected:
        raise LinkLostError("refused move: not connected to the controller")
    text = "; ".join(problems)
    if state.emergency_stopped or state.protective_stopped:
        hint = ("release the emergency stop at the pendant" if state.emergency_stopped else
                "inspect the cause, then call recover_protective_stop()")
        raise ProtectiveStopError(f"refused move: {text} ({hint})")
    raise SafetyError(f"refused move: {text}")
