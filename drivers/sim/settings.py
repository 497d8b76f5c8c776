"""Settings of a simulated cell as pure data (config sections): the arm's behaviour
(:class:`SimArmSettings`), the camera's (:class:`SimCameraSettings`) and the cell's ground truth
(:class:`SimCellTruth`). Units: metres, radians, seconds, pixels.

This module does not import the simulated devices (:mod:`drivers.sim.arm`, ``camera``,
``render``), so the cell config can hold these settings without choosing a driver. In a cell
config (``configs/sim_cell.yaml``):

- ``robot.sim`` is :class:`SimArmSettings` without ``limits`` and ``start_pose``: they come from
  ``robot.limits`` and ``robot.sim.initial_pose`` (default ``robot.start_pose``), see
  :meth:`SimArmSettings.section_input`; ``robot.sim.fault``: ``protective_stop``,
  ``program_stopped``, ``emergency_stop``, ``unreachable`` (for tests and demos);
- ``camera.sim`` is :class:`SimCameraSettings` (``fault``: ``unplugged``, ``dropped``);
- ``truth`` is :class:`SimCellTruth` with the file's ``setup``
  (:meth:`SimCellTruth.section_input`); :meth:`SimCellTruth.check_camera` checks ``camera.sim``
  against it.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BeforeValidator,
    Field,
    PrivateAttr,
    ValidationInfo,
    model_validator,
)

from armcal.core.config import (
    BadValue,
    ConfigModel,
    Expect,
    Missing,
    Problem,
    fill_in,
    vector,
    where_of,
)
from armcal.core.errors import InputError
from armcal.core.frames import Setup
from armcal.core.transforms import T_from_rotvec, check_rigid
from armcal.drivers.arm_section import ArmSection, RobotValues
from armcal.drivers.settings import MotionLimits, SetupName, TcpPose, tcp_pose_from_ur
from armcal.solver import BoardSpec, HandEye, Intrinsics, intrinsics_from_dict

ARM_FAULTS = ("none", "protective_stop", "program_stopped", "emergency_stop", "unreachable")
CAMERA_FAULTS = ("none", "unplugged", "dropped")


def _none_is_none(value: Any) -> Any:
    return "none" if value is None else value


_NonNegative = Annotated[float, Field(ge=0)]
_Positive = Annotated[float, Field(gt=0)]
_TcpOffset = vector(6, "a list of 6 numbers (UR pose of the TCP on the flange, m and rad)")
_Point = vector(3, "a list of 3 numbers (m, base frame)")


class SimArmSettings(ArmSection):
    """How the simulated arm behaves (the cell config's ``robot.sim``).

    Attributes:
        limits: motion limits every commanded move is checked against.
        start_pose: (4, 4) true ``T_base_tcp`` at power-on, metres (read-only array; a UR pose
            ``[x, y, z, rx, ry, rz]`` is accepted too).
        tcp_offset: (6,) TCP on the flange as a UR pose ``[x, y, z, rx, ry, rz]`` (m, rad),
            reported with every sample.
        shoulder: (3,) centre of the reach shell in the base frame, m (UR5e: 0.163 m up).
        reach_min, reach_max: radii of the reach shell for the flange, m.
        noise_translation_m, noise_rotation_rad: std of the Gaussian noise added per axis to
            reported poses (the arm's repeatability; 0: none).
        kinematic_error_mm: the arm's absolute error: its true kinematics (a UR5e with
            perturbed DH parameters, :mod:`drivers.sim.kinematic_error`) put the tool this far
            (RMS around the start pose, mm) from where the controller reports it; 0: exact.
        kinematic_seed: which perturbed arm (the same seed gives the same arm).
        time_scale: wall seconds per simulated second (see :mod:`drivers.sim.arm`).
        speed_slider: the pendant's speed fraction (0..1) applied to every move.
        link_timeout_s: wall seconds a move waits for a dropped link before raising.
        fault: initial fault: one of ``ARM_FAULTS`` (``protective_stop``: the arm starts in a
            protective stop; ``program_stopped``: the control program is not running;
            ``emergency_stop``: e-stop engaged; ``unreachable``: ``connect()`` fails).
    """

    set_elsewhere = {"limits": "robot.limits",
                     "start_pose": "robot.start_pose (or robot.sim.initial_pose)"}
    extra_keys = ("initial_pose",)

    limits: MotionLimits = Field(description="every move is checked against them")
    start_pose: TcpPose = Field(description="UR pose [x, y, z, rx, ry, rz], m and rad")
    tcp_offset: _TcpOffset = (0.0,) * 6
    shoulder: _Point = (0.0, 0.0, 0.163)
    reach_min: _NonNegative = 0.20
    reach_max: _Positive = 0.85
    noise_translation_m: _NonNegative = 0.0
    noise_rotation_rad: _NonNegative = 0.0
    kinematic_error_mm: Annotated[float, Field(ge=0, le=20)] = 0.0
    kinematic_seed: Annotated[int, Field(ge=0)] = 0
    time_scale: _Positive = 1.0
    speed_slider: Annotated[float, Field(ge=0, le=1)] = 1.0
    link_timeout_s: _Positive = 0.5
    fault: Annotated[Literal[ARM_FAULTS], BeforeValidator(_none_is_none)] = "none"

    @model_validator(mode="after")
    def _reach_shell_is_not_empty(self) -> SimArmSettings:
        if not self.reach_min < self.reach_max:
            raise Problem(f"{self.reach_min} is not below reach_max {self.reach_max}: need "
                          "0 <= reach_min < reach_max", key="reach_min")
        return self

    @classmethod
    def values_from_robot(cls, robot: RobotValues) -> dict[str, Any] | None:
        """``robot.limits`` and the start pose (None when either is unknown)."""
        if robot.limits is None or robot.start_pose is None:
            return None
        return {"limits": robot.limits, "start_pose": robot.start_pose}

    @classmethod
    def section_input(cls, section: Any, robot: RobotValues) -> Any:
        """The section with ``limits`` (``robot.limits``) and ``start_pose``: the section's own
        ``initial_pose`` (a UR pose, m and rad), else ``robot.start_pose`` (4, 4)."""
        if not isinstance(section, dict):
            return super().section_input(section, robot)
        data = dict(section)
        initial = data.pop("initial_pose", None)
        if initial is not None:
            try:
                robot = dataclasses.replace(robot, start_pose=tcp_pose_from_ur(initial))
            except BadValue as exc:
                raise BadValue(exc.expected, key="initial_pose", value=initial) from None
        return super().section_input(data, robot)




class SimCameraSettings(ConfigModel):
    """How the simulated camera behaves.

    Attributes:
        width, height: the image size the config expects, pixels; when given they must be the
            true intrinsics' (the camera renders with those). None: take them from there.
        fps: frame rate of the virtual clock, frames per (wall) second.
        buffers: driver buffers (V4L2 default 4), 1..32.
        latency_s: exposure start to availability, s; None: one frame period.
        blur_sigma_px, noise_std, exposure, light_gradient, background, supersample: passed to
            :func:`drivers.sim.render.render_board` (pixels, grey levels, gain, ramp, grey level,
            samples per pixel axis).
        stale_buffers: ``grab_after`` returns the oldest buffered frame without flushing.
        fault: initial fault, one of ``CAMERA_FAULTS`` (``unplugged``: ``open`` fails;
            ``dropped``: opens, but no frame ever arrives).
    """

    width: Annotated[int, Field(gt=0)] | None = None
    height: Annotated[int, Field(gt=0)] | None = None
    fps: _Positive = 30.0
    buffers: Annotated[int, Field(ge=1, le=32)] = 4
    latency_s: _NonNegative | None = None
    blur_sigma_px: _NonNegative = 0.0
    noise_std: _NonNegative = 0.0
    exposure: _NonNegative = 1.0
    light_gradient: Annotated[float, Field(ge=-2)] = 0.0
    background: Annotated[int, Field(ge=0, le=255)] = 110
    supersample: Annotated[int, Field(ge=1)] = 4
    stale_buffers: bool = False
    fault: Annotated[Literal[CAMERA_FAULTS], BeforeValidator(_none_is_none)] = "none"

    @property
    def readout_s(self) -> float:
        """Exposure start to availability, seconds."""
        return 1.0 / self.fps if self.latency_s is None else float(self.latency_s)


# ---- ground truth ----------------------------------------------------------------------------
_TRANSFORM_WORDS = "a 4x4 matrix, {matrix: 4x4} or {translation: [m], rotation_vector: [rad]}"


def _rigid(T: np.ndarray) -> np.ndarray:
    try:
        T = check_rigid(T, "@")
    except InputError as exc:
        raise ValueError(str(exc).removeprefix("@: ")) from None
    T = np.array(T, dtype=float)
    T.flags.writeable = False
    return T


def _transform(value: Any) -> np.ndarray:
    """A rigid (4, 4) transform, metres, from any of the forms of :data:`_TRANSFORM_WORDS`."""
    if isinstance(value, dict) and set(value) == {"matrix"}:
        value = value["matrix"]
    if isinstance(value, dict):
        for key in value:
            if key not in ("translation", "rotation_vector"):
                raise Problem("is not a key of a transform (known: matrix, rotation_vector, "
                              "translation)", key=str(key))
        if set(value) != {"translation", "rotation_vector"}:
            raise Problem("needs 'translation' (m) and 'rotation_vector' (rad), or 'matrix' (4x4)")
        parts = {}
        for key in ("translation", "rotation_vector"):
            v = value[key]
            if not (isinstance(v, (list, tuple)) and len(v) == 3):
                raise BadValue("a list of 3 numbers", key=key, value=v)
            try:
                parts[key] = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                raise BadValue("a list of 3 numbers", key=key, value=v) from None
        return _rigid(T_from_rotvec(parts["rotation_vector"], parts["translation"]))
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise BadValue(_TRANSFORM_WORDS) from None
    if T.shape != (4, 4):
        raise BadValue(_TRANSFORM_WORDS)
    return _rigid(T)


def _true_intrinsics(value: Any, info: ValidationInfo) -> Any:
    if isinstance(value, Intrinsics):
        return value
    return intrinsics_from_dict(value, where=f"{where_of(info)}: truth.intrinsics")


Transform = Annotated[np.ndarray, BeforeValidator(_transform), Expect(_TRANSFORM_WORDS)]


class SimCellTruth(ConfigModel):
    """What the simulated cell really is (what a calibration should recover).

    Attributes:
        setup: eye-to-hand or eye-in-hand (in a file: the file's ``setup``).
        T_base_camera, T_tcp_board: (4, 4) true unknowns of an eye-to-hand cell, m.
        T_tcp_camera, T_base_board: ... of an eye-in-hand cell (exactly the setup's two are set).
        square_size: the true square side, m (differs from the nominal board's, like a
            printer's scaling).
        marker_size: true ChArUco marker side, m (None: scaled with the square size).
        intrinsics: the true camera intrinsics.
        hand_eye: all of it as one :class:`~armcal.solver.handeye.HandEye`.
    """

    setup: SetupName
    T_base_camera: Transform | None = None
    T_tcp_board: Transform | None = None
    T_tcp_camera: Transform | None = None
    T_base_board: Transform | None = None
    square_size: Annotated[float, Field(gt=0, le=1)] = Field(description="the TRUE square "
                                                             "side, m")
    marker_size: Annotated[float, Field(gt=0)] | None = None
    intrinsics: Annotated[Intrinsics, BeforeValidator(_true_intrinsics)] = Field(
        description="the TRUE intrinsics, design.md 4.2 layout")
    _hand_eye: HandEye = PrivateAttr()

    @model_validator(mode="after")
    def _one_chain(self) -> SimCellTruth:
        first, second = self.setup.transform_names
        for other in self.setup.other.transform_names:
            if getattr(self, other) is not None:
                raise Problem(f"does not belong to a {self.setup} cell (it needs {first} and "
                              f"{second})", key=other)
        for key in (first, second):
            if getattr(self, key) is None:
                raise Missing(f"a {self.setup} sim cell needs {first}, {second}, square_size "
                              "and intrinsics", key=key)
        if self.marker_size is not None and self.marker_size > self.square_size:
            raise Problem(f"{self.marker_size} is larger than truth.square_size "
                          f"{self.square_size}", key="marker_size")
        self._hand_eye = HandEye.from_named(self.setup, {first: getattr(self, first),
                                                         second: getattr(self, second)},
                                            self.square_size, self.intrinsics)
        return self

    @classmethod
    def file_keys(cls) -> tuple[str, ...]:
        """The keys of a file's ``truth`` section (``setup`` is the file's own)."""
        return tuple(sorted(set(cls.model_fields) - {"setup"}))

    @classmethod
    def section_input(cls, section: Any, setup: Setup | None) -> Any:
        """What the truth is validated from, for a file's ``truth`` mapping: the section with
        the file's (validated) ``setup``; None when the setup is unknown."""
        if not isinstance(section, dict) or setup is None:
            return section if setup is not None else None
        return fill_in(section, {"setup": setup}, {"setup": "setup"})

    def check_camera(self, camera: SimCameraSettings) -> None:
        """Problem at ``camera.sim.width`` / ``height`` when it differs from the true
        intrinsics' (the simulated camera renders with those)."""
        for key, true in (("width", self.intrinsics.width), ("height", self.intrinsics.height)):
            asked = getattr(camera, key)
            if asked is not None and asked != true:
                raise Problem(f"is {asked!r} but the true intrinsics (truth.intrinsics) are for "
                              f"{key} {true}", key=f"camera.sim.{key}")

    @property
    def hand_eye(self) -> HandEye:
        """The true transforms, square side and intrinsics as one model."""
        return self._hand_eye

    def T_camera_board(self, T_base_tcp: np.ndarray) -> np.ndarray:
        """(4, 4) true board pose in the camera frame for a TRUE ``T_base_tcp`` (4, 4)."""
        return self._hand_eye.T_camera_board(T_base_tcp)

    def true_board(self, nominal: BoardSpec) -> BoardSpec:
        """The board as printed: ``nominal``'s layout with the true square (and marker) size."""
        if nominal.is_tag_target:  # every length of it (tag, gaps, tag poses) scales
            return nominal.scaled(self.square_size)
        marker = None
        if nominal.type == "charuco":
            marker = self.marker_size or nominal.marker_size * self.square_size / \
                nominal.square_size
        return dataclasses.replace(nominal, square_size=self.square_size, marker_size=marker)
