"""The composition root's driver factory: the one place that picks concrete drivers.

``open_arm(cfg)`` and ``open_camera(cfg)`` construct (but do not connect / open) the devices a
:class:`~armcal.capture.store.cell_config.CellConfig` names, from the settings the config already
validated at load (nothing is parsed again here):

- ``robot.driver: ur`` -> ``drivers.ur.arm.URArm(cfg.robot.ur)`` (its limits and settle values
  are ``robot.limits`` / ``robot.settle``);
- ``camera.driver: v4l2`` -> ``drivers.v4l2.camera.V4L2Camera(cfg.camera.v4l2)``;
- ``sim`` (both) -> one simulated cell (``drivers.sim.cell.build_sim_cell``): the arm and the
  camera of one config share it, whichever is asked for first.

Concrete drivers are imported lazily, so a missing ``ur_rtde`` only matters for a UR cell.
"""

from __future__ import annotations

import weakref

from armcal.capture.store.cell_config import CellConfig
from armcal.core.errors import InputError
from armcal.drivers.protocols import Arm, Camera

#: The simulated cell of each config (so its arm and camera share one), by identity.
_SIM_CELLS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: Seed of the simulated cell's pose and image noise (reproducible demos).
SIM_SEED = 0


def sim_cell(cfg: CellConfig):
    """The ``(SimArm, SimCamera)`` pair of a sim config, built once per config object."""
    cell = _SIM_CELLS.get(cfg)
    if cell is None:
        from armcal.drivers.sim.cell import SimCellSettings, build_sim_cell

        truth = sim_truth(cfg)
        settings = SimCellSettings(board=cfg.board, truth=truth, arm=cfg.robot.sim,
                                   camera=cfg.camera.sim)
        cell = build_sim_cell(settings, rng_seed=SIM_SEED)
        _SIM_CELLS[cfg] = cell
    return cell


def sim_truth(cfg: CellConfig):
    """The ground truth of a simulated cell (:class:`~armcal.drivers.sim.settings.SimCellTruth`)."""
    if cfg.robot.driver != "sim" or cfg.truth is None:
        raise InputError(f"{cfg.where}: not a simulated cell (robot.driver is "
                         f"{cfg.robot.driver!r})")
    return cfg.truth


def open_arm(cfg: CellConfig) -> Arm:
    """The arm ``cfg.robot`` names, constructed but not connected (call ``connect()``)."""
    if cfg.robot.driver == "sim":
        return sim_cell(cfg)[0]
    if cfg.robot.driver == "ur":
        from armcal.drivers.ur.arm import URArm

        return URArm(cfg.robot.ur)
    raise InputError(f"{cfg.where}: unknown robot.driver {cfg.robot.driver!r}")


def open_camera(cfg: CellConfig) -> Camera:
    """The camera ``cfg.camera`` names, constructed but not opened (call ``open()``)."""
    if cfg.camera.driver == "sim":
        return sim_cell(cfg)[1]
    if cfg.camera.driver == "v4l2":
        from armcal.drivers.v4l2.camera import V4L2Camera

        return V4L2Camera(cfg.camera.v4l2)
    raise InputError(f"{cfg.where}: unknown camera.driver {cfg.camera.driver!r}")
