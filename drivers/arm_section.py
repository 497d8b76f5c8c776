"""How an arm driver's own section of the cell config (``robot.<driver>``) is read: the base of
the arm drivers' settings models (:class:`ArmSection`).

The cell config (:mod:`armcal.capture.store.cell_config`) validates ``robot.limits``,
``robot.settle`` and ``robot.start_pose`` first and hands them to the driver's section as
:class:`RobotValues`. The section's model says which of its fields come from there
(:attr:`ArmSection.set_elsewhere`: a file sets them there only), which keys a file may write in
the section (:meth:`ArmSection.file_keys`), what the model is validated from
(:meth:`ArmSection.section_input`) and which ``robot.limits`` the driver accepts
(:meth:`ArmSection.check_robot_limits`). The cell config knows no more of a driver than that.
Units: those of :mod:`armcal.drivers.settings` (metres, seconds, m/s, rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from armcal.core.config import ConfigModel, fill_in
from armcal.drivers.settings import MotionLimits, SettleSettings


@dataclass(frozen=True)
class RobotValues:
    """What a cell config's ``robot`` section gives every arm driver, validated; each is None
    when it is absent or invalid (an invalid one has its own error).

    Attributes:
        limits: ``robot.limits``.
        settle: ``robot.settle``.
        start_pose: ``robot.start_pose``, (4, 4) ``T_base_tcp`` in metres (read-only).
    """

    limits: MotionLimits | None
    settle: SettleSettings | None
    start_pose: np.ndarray | None = None


class ArmSection(ConfigModel):
    """A config model that is also an arm driver's section of the cell config.

    Subclasses name the fields the cell config fills in (:attr:`set_elsewhere`) and say how
    (:meth:`values_from_robot`); a section with extra keys of its own that are not fields
    (:attr:`extra_keys`) reads them in :meth:`section_input`.
    """

    #: Fields the cell config sets elsewhere -> where a file sets them (for messages).
    set_elsewhere: ClassVar[dict[str, str]] = {}
    #: Keys a file may write in the section that are not fields of the model.
    extra_keys: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def file_keys(cls) -> tuple[str, ...]:
        """The keys a file may write in the section, sorted (listed by "unknown key" errors)."""
        return tuple(sorted({*cls.model_fields, *cls.extra_keys} - set(cls.set_elsewhere)))

    @classmethod
    def values_from_robot(cls, robot: RobotValues) -> dict[str, Any] | None:
        """The values of the :attr:`set_elsewhere` fields from ``robot``; None when one of them
        is unknown (its own error is reported)."""
        return {}

    @classmethod
    def section_input(cls, section: Any, robot: RobotValues) -> Any:
        """What the model is validated from: the section as written (None reads as empty) with
        the values :meth:`values_from_robot` gives added; None when one of those is unknown.
        Problem when the section sets one of them itself, naming where it belongs."""
        section = {} if section is None else section
        if not isinstance(section, dict):
            return section  # reported by the model: must be a mapping
        values = cls.values_from_robot(robot)
        if values is None:
            return None
        return fill_in(section, values, cls.set_elsewhere) if values else section

    @classmethod
    def check_robot_limits(cls, limits: MotionLimits) -> MotionLimits:
        """``robot.limits`` unchanged when the driver accepts them, else Problem at the key
        (relative to ``robot.limits``). Any valid limits, unless a driver says otherwise."""
        return limits
