"""The robot's pose error level as one value: per-axis sigmas of a tool pose (docs/method.md,
"Robot error"). Imports nothing of armcal, so that every solver module can use it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RobotSigma:
    """Per-axis standard deviation of a reported tool pose: ``translation_m`` (m, each of x, y,
    z) and ``rotation_rad`` (rad, each of the three small-angle rotation axes)."""

    translation_m: float
    rotation_rad: float

    def per_axis(self) -> np.ndarray:
        """(6,) ``(t, t, t, r, r, r)``: the sigma of each component of a pose correction
        ``(rho m, phi rad)``."""
        return np.array([self.translation_m] * 3 + [self.rotation_rad] * 3)
