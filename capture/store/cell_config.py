"""The cell configuration: one YAML file naming the setup, board, intrinsics, robot and camera,
parsed once into typed, frozen objects (:class:`CellConfig`, pydantic models).

Layout (``configs/sim_cell.yaml`` and ``configs/ur_cell_example.yaml`` are complete, commented
examples)::

    setup: eye-to-hand              # or eye-in-hand
    board: boards/board.yaml        # design.md 4.1: a path relative to this file, or inline
    intrinsics: null                # null (estimate from images), a 4.2 path, or inline 4.2
    robot:
      driver: ur                    # ur | sim
      limits: {workspace_min: [x, y, z], workspace_max: [x, y, z], max_speed, max_acceleration,
               max_joint_speed, max_joint_acceleration}     # m, m/s, m/s^2, rad/s, rad/s^2
      settle: {dwell_s, speed_tol, timeout_s}               # s, m/s, s
      recovery: {arm_retry_budget_s, camera_retry_budget_s, retry_backoff_s,
                 retry_backoff_max_s, pose_attempts}        # s, s, s, s, count
      start_pose: [x, y, z, rx, ry, rz]                     # UR pose, m and rad (sim: required)
      ur: {host, ...}               # drivers.ur.settings.URSettings (driver ur only)
      sim: {...}                    # drivers.sim.settings.SimArmSettings (driver sim only)
    camera:
      driver: v4l2                  # v4l2 | sim
      v4l2: {device, ...}           # drivers.v4l2.settings.V4L2Settings (driver v4l2 only)
      sim: {...}                    # drivers.sim.settings.SimCameraSettings (driver sim only)
    truth: {...}                    # simulated cells only: the cell's ground truth
    plan: {...}                     # plan_config.PlanConfig: poses, stopping target
    validation: {rms_mm, p95_mm, rms_px, drift_mm}  # validation thresholds (mm, mm, px, mm)
    frame_names: {base, flange, tcp, camera_link, camera_optical, board,
                  camera_link_to_optical}   # ROS frame ids; rep103 or [x, y, z, r, p, y]

Every section is validated at load, the driver sections included (a typo under ``camera.v4l2``
fails ``armcal plan`` as it fails ``armcal check``). Each driver section is its driver's model;
an arm driver's model (:class:`~armcal.drivers.arm_section.ArmSection`) also says what it takes
from ``robot.limits`` / ``settle`` / ``start_pose`` and which limits it accepts. Every error is ONE
:class:`~armcal.core.errors.InputError` line naming the file and the key
(``robot.limits.max_speed``), see :mod:`armcal.core.config`. ``robot.ur`` gets ``limits`` and
the settle values from ``robot.limits`` / ``robot.settle``, ``robot.sim`` its limits and start
pose likewise: giving them in the driver section is an error naming where they belong.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BeforeValidator,
    Field,
    PrivateAttr,
    ValidationInfo,
    field_validator,
    model_validator,
)

from armcal.capture.store.plan_config import (
    FrameNamesConfig,
    PlanConfig,
    PlanPoseSettings,
    ValidationConfig,
)
from armcal.capture.store.yaml_io import load_board, load_intrinsics, load_yaml
from armcal.core.config import (
    BadValue,
    ConfigModel,
    Missing,
    Problem,
    parse,
    where_of,
)
from armcal.core.errors import InputError
from armcal.core.frames import Setup
from armcal.drivers.arm_section import ArmSection, RobotValues
from armcal.drivers.settings import MotionLimits, SettleSettings, SetupName, TcpPose
from armcal.drivers.sim.settings import SimArmSettings, SimCameraSettings, SimCellTruth
from armcal.drivers.ur.settings import URSettings
from armcal.drivers.v4l2.settings import V4L2Settings
from armcal.solver import BoardSpec, Intrinsics, board_from_dict

__all__ = ["CellConfig", "RobotConfig", "CameraConfig", "RecoverySettings", "PlanConfig",
           "PlanPoseSettings", "ValidationConfig", "builtin_config_path", "load_cell_config",
           "cell_config_from_dict"]

#: ``robot.driver`` -> the model of the driver's own section ``robot.<driver>`` (the model
#: says what it takes from robot.limits / settle / start_pose and which limits it accepts).
ARM_SECTIONS: dict[str, type[ArmSection]] = {"sim": SimArmSettings, "ur": URSettings}
ROBOT_DRIVERS = tuple(ARM_SECTIONS)
CAMERA_DRIVERS = ("sim", "v4l2")

_Positive = Annotated[float, Field(gt=0)]


class RecoverySettings(ConfigModel):
    """How a capture rides out a fault (``robot.recovery``): an arm link lost or a camera
    unplugged is retried for up to ``arm_retry_budget_s`` / ``camera_retry_budget_s`` seconds
    (waits from ``retry_backoff_s`` doubling to ``retry_backoff_max_s``), a pose is tried
    ``pose_attempts`` times; past a budget the session closes, resumable."""

    arm_retry_budget_s: Annotated[float, Field(ge=0)] = 30.0
    camera_retry_budget_s: Annotated[float, Field(ge=0)] = 30.0
    retry_backoff_s: _Positive = 0.5
    retry_backoff_max_s: _Positive = 2.0
    pose_attempts: Annotated[int, Field(ge=1, le=10)] = 2


def _driver_section(value: Any, info: ValidationInfo, section: str, parent: str) -> Any:
    """The raw ``{parent}.{section}`` mapping when ``{parent}.driver`` is ``section`` (None reads
    as empty), None when the driver is another (Problem if the section is there anyway)."""
    driver = info.data.get("driver")
    if driver == section:
        return {} if value is None else value
    if value is not None and driver is not None:
        raise Problem(f"is only read when {parent}.driver is {section!r} (it is {driver!r}): "
                      "remove it or comment it out")
    return None


class _KeepsRaw(ConfigModel):
    """A section that also keeps the mapping as written (:attr:`raw`, for session headers)."""

    _raw: dict = PrivateAttr(default_factory=dict)

    @model_validator(mode="wrap")
    @classmethod
    def _keep_raw(cls, data: Any, handler):
        section = handler(data)
        if isinstance(data, dict):
            section._raw = dict(data)
        return section

    @property
    def raw(self) -> dict:
        """The section as written in the file."""
        return self._raw


class RobotConfig(_KeepsRaw):
    """The ``robot:`` section.

    Attributes:
        driver: ``"ur"`` or ``"sim"``.
        limits: motion limits (``robot.limits``).
        settle: settle criteria (``robot.settle``).
        recovery: fault budgets of a capture (``robot.recovery``).
        start_pose: (4, 4) ``T_base_tcp`` (read-only) where the board is well in view, or None.
        ur: the UR adapter's settings (driver ur; limits and settle values filled in), or None.
        sim: the simulated arm's settings (driver sim; limits and start pose filled in), or None.
        raw: the whole ``robot`` mapping as written.
    """

    section_keys = {name: section.file_keys() for name, section in ARM_SECTIONS.items()}

    driver: Literal[ROBOT_DRIVERS] = Field(description="ur or sim")
    limits: MotionLimits = Field(description="every move is checked against them")
    settle: SettleSettings = Field(default_factory=SettleSettings)
    recovery: RecoverySettings = Field(default_factory=RecoverySettings)
    start_pose: TcpPose | None = Field(None, validate_default=True)
    ur: URSettings | None = Field(None, validate_default=True)
    sim: SimArmSettings | None = Field(None, validate_default=True)

    @field_validator("limits")
    @classmethod
    def _limits_fit_the_driver(cls, limits: MotionLimits, info: ValidationInfo) -> MotionLimits:
        section = ARM_SECTIONS.get(info.data.get("driver"))
        return limits if section is None else section.check_robot_limits(limits)

    @field_validator("start_pose", mode="before")
    @classmethod
    def _start_pose_for_sim(cls, value: Any, info: ValidationInfo) -> Any:
        if value is None and info.data.get("driver") == "sim":
            raise Missing("UR pose [x, y, z, rx, ry, rz]: the simulated arm starts there")
        return value

    @field_validator(*ARM_SECTIONS, mode="before")
    @classmethod
    def _driver_section_input(cls, value: Any, info: ValidationInfo) -> Any:
        section = _driver_section(value, info, info.field_name, "robot")
        if section is None:
            return None
        robot = RobotValues(limits=info.data.get("limits"), settle=info.data.get("settle"),
                            start_pose=info.data.get("start_pose"))
        return ARM_SECTIONS[info.field_name].section_input(section, robot)

    @model_validator(mode="after")
    def _start_pose_in_workspace(self) -> RobotConfig:
        if self.start_pose is not None and not self.limits.contains(self.start_pose):
            where = [round(float(v), 4) for v in self.start_pose[:3, 3]]
            raise Problem(f"puts the TCP at {where} m, outside the workspace box of "
                          "robot.limits", key="start_pose")
        return self


class CameraConfig(_KeepsRaw):
    """The ``camera:`` section: ``driver`` (``"v4l2"`` or ``"sim"``), the driver's settings
    (``v4l2`` or ``sim``; the other is None) and ``raw`` (the whole section as written)."""

    driver: Literal[CAMERA_DRIVERS] = Field(description="v4l2 or sim")
    v4l2: V4L2Settings | None = Field(None, validate_default=True)
    sim: SimCameraSettings | None = Field(None, validate_default=True)

    @field_validator("v4l2", "sim", mode="before")
    @classmethod
    def _only_the_drivers(cls, value: Any, info: ValidationInfo) -> Any:
        return _driver_section(value, info, info.field_name, "camera")


def _empty_if_none(value: Any) -> Any:
    return {} if value is None else value


def _board(value: Any, info: ValidationInfo) -> Any:
    if isinstance(value, BoardSpec):
        return value
    if isinstance(value, str):
        return load_board(Path((info.context or {}).get("base_dir") or ".") / value)
    if isinstance(value, dict):
        return board_from_dict(value, where=f"{where_of(info)}: board")
    raise BadValue("a file path or a mapping")


def _intrinsics(value: Any, info: ValidationInfo) -> Any:
    if value is None or isinstance(value, Intrinsics):
        return value
    if isinstance(value, str):
        return load_intrinsics(Path((info.context or {}).get("base_dir") or ".") / value)
    if isinstance(value, dict):
        from armcal.solver import intrinsics_from_dict

        return intrinsics_from_dict(value, where=f"{where_of(info)}: intrinsics")
    raise BadValue("null, a file path or a mapping")


class CellConfig(ConfigModel):
    """A validated cell configuration (compared and hashed by identity).

    Attributes:
        path: the file it was read from (None when built from a mapping).
        where: the source, for messages.
        setup: eye-to-hand or eye-in-hand.
        board: the nominal board.
        intrinsics: known intrinsics, or None (to be estimated from the images).
        robot, camera: the device sections, the drivers' settings included.
        truth: the ground truth of a simulated cell, else None.
        plan: the pose plan and stopping target (defaults when absent).
        validation: the validation thresholds (each None: the default).
        frame_names: the cell's ROS frame names (each None: armcal's default).
    """

    section_keys = {"truth": SimCellTruth.file_keys()}

    setup: SetupName = Setup.EYE_TO_HAND
    board: Annotated[BoardSpec, BeforeValidator(_board)] = Field(
        description="a board file path or a 4.1 mapping")
    intrinsics: Annotated[Intrinsics | None, BeforeValidator(_intrinsics)] = None
    robot: RobotConfig = Field(description="driver, limits, ...")
    camera: CameraConfig = Field(description="driver, ...")
    truth: SimCellTruth | None = Field(None, validate_default=True)
    plan: Annotated[PlanConfig, BeforeValidator(_empty_if_none)] = Field(
        default_factory=PlanConfig)
    validation: Annotated[ValidationConfig, BeforeValidator(_empty_if_none)] = Field(
        default_factory=ValidationConfig)
    frame_names: Annotated[FrameNamesConfig, BeforeValidator(_empty_if_none)] = Field(
        default_factory=FrameNamesConfig)
    _path: Path | None = PrivateAttr(None)
    _where: str = PrivateAttr("cell config")

    @field_validator("truth", mode="before")
    @classmethod
    def _truth_for_sim(cls, value: Any, info: ValidationInfo) -> Any:
        robot = info.data.get("robot")
        if robot is None:
            return None  # the robot section's error is reported
        if robot.driver == "sim":
            if value is None:
                raise Missing("a simulated cell needs its ground truth: see "
                              "configs/sim_cell.yaml")
            return SimCellTruth.section_input(value, info.data.get("setup"))
        if value is not None:
            raise Problem("is only for a simulated cell (robot.driver: sim)")
        return None

    @model_validator(mode="after")
    def _one_cell(self, info: ValidationInfo) -> CellConfig:
        robot, camera = self.robot.driver, self.camera.driver
        if (robot == "sim") != (camera == "sim"):
            raise Problem(f"robot.driver is {robot!r} but camera.driver is {camera!r}: a "
                          "simulated cell needs both to be 'sim'")
        if self.truth is not None and self.camera.sim is not None:
            self.truth.check_camera(self.camera.sim)
        context = info.context or {}
        self._path = context.get("path")
        self._where = context.get("where", "cell config")
        return self

    @property
    def path(self) -> Path | None:
        """The file it was read from (None when built from a mapping)."""
        return self._path

    @property
    def where(self) -> str:
        """The source, for messages."""
        return self._where

    def __eq__(self, other: object) -> bool:
        return self is other

    def __hash__(self) -> int:
        return id(self)


def builtin_config_path(name: str = "sim_cell.yaml") -> Path:
    """Path of a YAML file installed with the ``configs`` package (e.g. ``"sim_cell.yaml"``,
    ``"boards/charuco_5x7_36mm.yaml"``); InputError listing what exists when missing."""
    root = Path(str(files("armcal.configs")))
    path = root / name
    if not path.is_file():
        available = sorted(str(p.relative_to(root)) for p in root.rglob("*.yaml"))
        raise InputError(f"no built-in config {name!r} (available: {', '.join(available)})")
    return path


def load_cell_config(path: Path) -> CellConfig:
    """Read and validate a cell config file; paths inside it are relative to its folder."""
    path = Path(path)
    data = load_yaml(path, "cell config")
    return cell_config_from_dict(data, where=str(path), base_dir=path.parent, path=path)


def cell_config_from_dict(data: Any, where: str, base_dir: Path | None = None,
                          path: Path | None = None) -> CellConfig:
    """Validate a cell config mapping; ``where`` names it in errors, ``base_dir`` resolves the
    relative board / intrinsics paths (default: the current folder)."""
    return parse(CellConfig, data, where, context={"base_dir": base_dir, "path": path})
