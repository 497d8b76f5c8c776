"""Config values every driver shares, and the cell config with them (typed config sections,
:class:`~armcal.core.config.ConfigModel`): the motion limits (``robot.limits``), when the arm
counts as settled (``robot.settle``), a TCP pose as a file writes it (:data:`TcpPose`) and the
setup's name (:data:`SetupName`).

Frames and units: poses are ``T_base_tcp`` (4, 4) in metres, base frame; UR poses
``[x, y, z, rx, ry, rz]`` are metres and a rotation vector in radians; speeds m/s (TCP) or
rad/s (joint), accelerations m/s^2 or rad/s^2, times seconds.
"""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from pydantic import BeforeValidator, Field, model_validator

from armcal.core.config import BadValue, ConfigModel, Expect, Problem, is_number, vector
from armcal.core.frames import SETUP_NAMES, Setup
from armcal.core.transforms import T_from_ur_pose, check_rigid

#: A positive, finite limit (speed or acceleration).
_PositiveLimit = Annotated[float, Field(gt=0)]
#: A corner of the workspace box: 3 finite numbers, m, base frame.
_Corner = vector(3, "a list of 3 numbers (m, base frame)")
_LIMIT_FIELDS = ("workspace_min", "workspace_max", "max_speed", "max_acceleration",
                 "max_joint_speed", "max_joint_acceleration")


class MotionLimits(ConfigModel):
    """Configured limits every commanded motion must respect (a config section:
    ``robot.limits``).

    Attributes:
        workspace_min, workspace_max: (3,) corners of the allowed TCP box in the base frame, m,
            as tuples of floats (numpy math works on them); lists and arrays are accepted.
        max_speed: TCP linear speed limit, m/s.
        max_acceleration: TCP linear acceleration limit, m/s^2.
        max_joint_speed: joint speed limit, rad/s.
        max_joint_acceleration: joint acceleration limit, rad/s^2.

    Positional arguments are the fields in that order (``MotionLimits(lo, hi)``).
    """

    workspace_min: _Corner = Field(description="3 numbers, m, base frame")
    workspace_max: _Corner = Field(description="3 numbers, m, base frame")
    max_speed: _PositiveLimit = 0.25
    max_acceleration: _PositiveLimit = 0.5
    max_joint_speed: _PositiveLimit = 0.5
    max_joint_acceleration: _PositiveLimit = 1.0

    def __init__(self, /, *args: Any, **data: Any):
        super().__init__(**dict(zip(_LIMIT_FIELDS, args)), **data)

    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]  # see ConfigModel

    @model_validator(mode="after")
    def _box_is_not_empty(self) -> MotionLimits:
        lo, hi = self.workspace_min, self.workspace_max
        if not all(a < b for a, b in zip(lo, hi)):
            raise Problem(f"{list(lo)} must be below workspace_max {list(hi)} on every axis",
                          key="workspace_min")
        return self

    def contains(self, T_base_tcp: np.ndarray) -> bool:
        """True when the TCP position of ``T_base_tcp`` (4, 4) lies inside the workspace box."""
        p = np.asarray(T_base_tcp, dtype=float)[:3, 3]
        return bool(np.all(p >= self.workspace_min) and np.all(p <= self.workspace_max))


def tcp_pose_from_ur(value: Any) -> np.ndarray:
    """The (4, 4) read-only ``T_base_tcp`` of a UR pose ``[x, y, z, rx, ry, rz]`` (m, rad) from a
    config file (a (4, 4) array is taken as is, checked); BadValue otherwise."""
    if hasattr(value, "tolist") and np.shape(value) == (4, 4):
        return _read_only(check_rigid(np.array(value, dtype=float), "pose"))
    if not (isinstance(value, (list, tuple)) and len(value) == 6
            and all(is_number(v) for v in value)):
        raise BadValue(_UR_POSE_WORDS)
    return _read_only(T_from_ur_pose(np.asarray(value, dtype=float)))


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


_UR_POSE_WORDS = "a list of 6 numbers (UR pose [x, y, z, rx, ry, rz], m and rad)"
#: A TCP pose in a config file: a UR pose ``[x, y, z, rx, ry, rz]`` (m, rotation vector rad),
#: read as the (4, 4) ``T_base_tcp`` (a read-only float array; a 4x4 array is taken as is).
TcpPose = Annotated[np.ndarray, BeforeValidator(tcp_pose_from_ur), Expect(_UR_POSE_WORDS)]


_Positive = Annotated[float, Field(gt=0)]


class SettleSettings(ConfigModel):
    """When the arm counts as settled (``robot.settle``): TCP speed below ``speed_tol`` (m/s)
    for ``dwell_s`` seconds, within ``timeout_s`` seconds (the arguments of
    :meth:`~armcal.drivers.protocols.Arm.wait_settled`)."""

    dwell_s: _Positive = 0.3
    speed_tol: _Positive = 1e-3
    timeout_s: _Positive = 5.0


def _setup(value: Any) -> Setup:
    if isinstance(value, Setup):
        return value
    if isinstance(value, str) and value in SETUP_NAMES:
        return Setup(value)
    raise BadValue("one of " + ", ".join(SETUP_NAMES))


#: The setup in a config file: ``eye-to-hand`` or ``eye-in-hand``, read as a
#: :class:`~armcal.core.frames.Setup`.
SetupName = Annotated[Setup, BeforeValidator(_setup)]
