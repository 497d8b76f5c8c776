"""The simulated arm's "IK": a reachability model, and placeholder joint angles.

The flange (``T_base_tcp @ inv(T_flange_tcp)``) must stay in a spherical shell
``reach_min .. reach_max`` (m) around the shoulder point (base frame) along the whole straight
path of a move (position linear, rotation slerp, as :mod:`drivers.sim.motion` moves). Joint
angles are a placeholder: a smooth function of the flange pose (rad), not UR inverse kinematics.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from armcal.core.errors import SafetyError
from armcal.core.transforms import invert_T
from armcal.drivers.sim.motion import Segment
from armcal.drivers.sim.settings import SimArmSettings

#: Reachability is checked at this many points along a path.
PATH_CHECKS = 64


class ReachShell:
    """Reachability of the simulated arm ``settings`` with the TCP ``T_flange_tcp`` (4, 4, m)."""

    def __init__(self, settings: SimArmSettings, T_flange_tcp: np.ndarray):
        self.settings = settings
        self._T_tcp_flange = invert_T(T_flange_tcp)

    def joints(self, T_base_tcp: np.ndarray) -> np.ndarray:
        """(6,) placeholder joint angles (rad) for the TCP pose ``T_base_tcp`` (4, 4, m)."""
        T_flange = T_base_tcp @ self._T_tcp_flange
        p = T_flange[:3, 3] - self.settings.shoulder
        r = float(np.linalg.norm(p))
        elbow = math.acos(min(max(r / self.settings.reach_max, -1.0), 1.0))
        wrist = Rotation.from_matrix(T_flange[:3, :3]).as_euler("zyz")
        return np.array([math.atan2(p[1], p[0]), -math.atan2(p[2], math.hypot(p[0], p[1])) - elbow,
                         2 * elbow, *wrist])

    def check_path(self, T_from: np.ndarray, T_to: np.ndarray) -> None:
        """SafetyError when the flange leaves the reach shell on the straight path from
        ``T_from`` to ``T_to`` (both ``T_base_tcp``, 4x4, m)."""
        seg = Segment(0.0, 1.0, T_from, T_to, 1.0, ((0.0, 0.0, 1.0, 0.0),), 1.0)
        s = self.settings
        for u in np.linspace(0.0, 1.0, PATH_CHECKS):
            flange = seg.pose(float(u)) @ self._T_tcp_flange
            r = float(np.linalg.norm(flange[:3, 3] - s.shoulder))
            if not (s.reach_min <= r <= s.reach_max):
                where = "target" if u == 1.0 else f"path at {u:.0%}"
                raise SafetyError(f"refused move: {where} not reachable: flange {r * 1000:.0f} mm "
                                  f"from the shoulder (reach {s.reach_min * 1000:.0f} .. "
                                  f"{s.reach_max * 1000:.0f} mm)")
