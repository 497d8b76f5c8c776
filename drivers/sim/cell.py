"""A simulated cell: all its settings (:class:`SimCellSettings`, as read from a cell-config-shaped
mapping) and the factory that builds one :class:`~drivers.sim.arm.SimArm` and one
:class:`~drivers.sim.camera.SimCamera` sharing it.

:meth:`SimCellSettings.from_dict` reads a mapping laid out like a cell config file
(``configs/sim_cell.yaml``); only these keys are read (others, such as ``robot.driver`` or
``robot.settle``, belong to the capture side and are ignored here)::

    setup: eye-to-hand                 # or eye-in-hand
    board: {...}                       # design.md 4.1, the NOMINAL board as the user measured it
    robot:
      limits: {workspace_min: [x, y, z], workspace_max: [x, y, z], max_speed: ..., ...}
      start_pose: [x, y, z, rx, ry, rz]   # UR pose (m, rad); the sim arm starts there
      sim: {initial_pose, tcp_offset, shoulder, reach_min, reach_max, noise_translation_m,
            noise_rotation_rad, time_scale, speed_slider, link_timeout_s, fault}
    camera:
      sim: {width, height, fps, buffers, latency_s, blur_sigma_px, noise_std, exposure,
            light_gradient, background, supersample, stale_buffers, fault}
    truth:
      T_base_camera: {translation: [m], rotation_vector: [rad]}   # eye-to-hand; or {matrix: 4x4}
      T_tcp_board: {...}                                         # eye-to-hand
      T_tcp_camera: {...}, T_base_board: {...}                   # eye-in-hand instead
      square_size: 0.02562             # the TRUE square size, m
      marker_size: ...                 # ChArUco only, optional: default scales with square_size
      intrinsics: {...}                # the TRUE intrinsics, design.md 4.2 layout

The sections are the models of :mod:`drivers.sim.settings` (which the cell config holds too).
Faults for tests and demos: ``robot.sim.fault`` (``protective_stop``, ``program_stopped``,
``emergency_stop``, ``unreachable``) and ``camera.sim.fault`` (``unplugged``, ``dropped``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from pydantic import (
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from armcal.core.config import ConfigModel, parse, where_of
from armcal.core.frames import Setup
from armcal.drivers.arm_section import RobotValues
from armcal.drivers.settings import MotionLimits, SetupName, TcpPose
from armcal.drivers.sim.arm import SimArm
from armcal.drivers.sim.camera import SimCamera
from armcal.drivers.sim.settings import SimArmSettings, SimCameraSettings, SimCellTruth
from armcal.solver import BoardSpec, board_from_dict

__all__ = ["SimCellSettings", "SimCellTruth", "SimArmSettings", "SimCameraSettings",
           "build_sim_cell"]


@dataclass(frozen=True)
class SimCellSettings:
    """Everything needed to build a simulated cell (:func:`drivers.sim.cell.build_sim_cell`).

    Attributes:
        board: the nominal board (as the user measured it; the camera renders ``truth``'s).
        truth: the cell's ground truth.
        arm: simulated arm behaviour (includes the motion limits).
        camera: simulated camera behaviour.
    """

    board: BoardSpec
    truth: SimCellTruth
    arm: SimArmSettings
    camera: SimCameraSettings

    @classmethod
    def from_dict(cls, mapping: Any, where: str) -> SimCellSettings:
        """Read a cell-config-shaped mapping (module docstring); InputError names ``where``
        and the key (``robot.sim.time_scale``)."""
        cell = parse(_SimCellFile, mapping, where)
        return cls(board=cell.board, truth=cell.truth, arm=cell.robot.sim,
                   camera=cell.camera.sim)


def _board(value: Any, info: ValidationInfo) -> Any:
    if isinstance(value, BoardSpec):
        return value
    return board_from_dict(value, where=f"{where_of(info)}: board")


def _empty_if_none(value: Any) -> Any:
    return {} if value is None else value


class _SimRobotFile(ConfigModel):
    """``robot`` as the simulated arm reads it."""

    model_config = ConfigDict(extra="ignore")
    section_keys = {"sim": SimArmSettings.file_keys()}

    limits: MotionLimits = Field(description="every move is checked against them")
    start_pose: TcpPose = Field(description="UR pose [x, y, z, rx, ry, rz]")
    sim: SimArmSettings | None = Field(None, validate_default=True)

    @field_validator("sim", mode="before")
    @classmethod
    def _fill_in(cls, value: Any, info: ValidationInfo) -> Any:
        robot = RobotValues(limits=info.data.get("limits"), settle=None,
                            start_pose=info.data.get("start_pose"))
        return SimArmSettings.section_input(value, robot)


class _SimCameraFile(ConfigModel):
    """``camera`` as the simulated camera reads it."""

    model_config = ConfigDict(extra="ignore")

    sim: Annotated[SimCameraSettings, BeforeValidator(_empty_if_none)] = Field(
        default_factory=SimCameraSettings)


class _SimCellFile(ConfigModel):
    """A cell config as the simulated cell reads it (other keys are ignored)."""

    model_config = ConfigDict(extra="ignore")
    section_keys = {"truth": SimCellTruth.file_keys()}

    setup: SetupName = Setup.EYE_TO_HAND
    board: Annotated[BoardSpec, BeforeValidator(_board)] = Field(
        description="a design.md 4.1 board mapping")
    robot: _SimRobotFile = Field(description="limits, start_pose, sim")
    camera: _SimCameraFile = Field(default_factory=_SimCameraFile)
    truth: SimCellTruth = Field(description="the ground truth: see configs/sim_cell.yaml")

    @field_validator("truth", mode="before")
    @classmethod
    def _with_setup(cls, value: Any, info: ValidationInfo) -> Any:
        return SimCellTruth.section_input(value, info.data.get("setup"))

    @model_validator(mode="after")
    def _camera_fits_truth(self) -> _SimCellFile:
        self.truth.check_camera(self.camera.sim)
        return self


def build_sim_cell(settings: SimCellSettings, rng_seed: int | None = 0
                   ) -> tuple[SimArm, SimCamera]:
    """One simulated arm and one camera sharing a cell: the camera renders the true board at
    the arm's true pose at each frame's time. ``rng_seed`` seeds pose and image noise (None:
    not reproducible). Neither device is connected/opened yet."""
    arm_rng, camera_rng = np.random.default_rng(rng_seed).spawn(2)
    arm = SimArm(settings.arm, rng=arm_rng)
    truth = settings.truth

    def T_camera_board_at(t: float) -> np.ndarray:
        return truth.T_camera_board(arm.true_pose_at(t))

    camera = SimCamera(settings.camera, truth.true_board(settings.board), truth.intrinsics,
                       T_camera_board_at, rng=camera_rng)
    return arm, camera
