"""Prior knowledge the solve uses, in physical units: the arm's error level, the square size's
tolerance and how far factory intrinsics may be off (docs/method.md, "Priors").

- Robot: each reported tool pose is a measurement with a per-axis standard deviation. The
  preset is the arm's *absolute* accuracy (what its kinematic errors put the tool off by), not
  its repeatability: a UR repeats to 0.03-0.05 mm but is 0.5-5 mm off absolutely, smoothly in
  the pose. The solve estimates the level from the data and starts from the preset.
- Square size: a printed board's scale is right to about a percent; the board file may say
  better or worse (``square_size_tolerance``, relative, one standard deviation).
- Intrinsics given with a session (a camera's factory values) are refined under a prior of
  this size: focal length about 1.5 %, principal point about 1 % of the width, distortion by
  a few hundredths. Intrinsics estimated from the session itself are refined without a prior
  (the data that made them are already in the solve).

Converting these to rows of the least-squares problem (``theta`` units) is
:func:`global_prior_rows`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.core.errors import InputError
from armcal.solver.camera_model import Intrinsics
from armcal.solver.state_index import StateIndex


@dataclass(frozen=True)
class RobotErrorPrior:
    """An arm type: per-axis standard deviation of a reported tool pose (its absolute accuracy,
    the solve's starting level), and of its repeatability (the white part of the error: the
    rest comes from kinematic errors, is smooth in the pose, and is shared by nearby poses).
    Translations in metres, rotations in radians."""

    name: str
    translation_m: float
    rotation_rad: float
    repeatability_m: float
    repeatability_rad: float
    what: str


_DEG = float(np.radians(1.0))
#: Arm presets (``--robot-model``). The level is a starting point: the solve estimates it.
#: Repeatability per axis is about a third of the ISO 9283 figure (a 3-sigma distance).
ROBOT_PRESETS = {
    "ur": RobotErrorPrior("ur", 1.0e-3, 0.05 * _DEG, 5e-5, 0.01 * _DEG,
                          "Universal Robots arm: repeatability +-0.03..0.05 mm, uncalibrated "
                          "absolute accuracy 0.5-5 mm"),
    "industrial": RobotErrorPrior("industrial", 0.5e-3, 0.03 * _DEG, 3e-5, 0.005 * _DEG,
                                  "six-axis industrial arm (ABB, KUKA, Fanuc), uncalibrated"),
    "cobot": RobotErrorPrior("cobot", 2.0e-3, 0.15 * _DEG, 1e-4, 0.02 * _DEG,
                             "light collaborative arm with joint-torque sensing (Franka)"),
    "calibrated": RobotErrorPrior("calibrated", 1.0e-4, 0.01 * _DEG, 5e-5, 0.01 * _DEG,
                                  "an arm with a kinematic calibration (near its repeatability)"),
}
DEFAULT_ROBOT_MODEL = "ur"
#: Relative one-sigma tolerance of a printed board's square size, when the board file is silent.
DEFAULT_SQUARE_TOLERANCE = 0.01


def robot_preset(name: str) -> RobotErrorPrior:
    """The preset called ``name``; InputError listing the presets otherwise."""
    if name not in ROBOT_PRESETS:
        raise InputError(f"robot model must be one of {', '.join(ROBOT_PRESETS)}, got {name!r}")
    return ROBOT_PRESETS[name]


@dataclass(frozen=True)
class IntrinsicsPrior:
    """How far given (factory) intrinsics may be off, one standard deviation: focal length
    relative, principal point as a fraction of the image width, distortion coefficients
    absolute (k1, k2; p1, p2; the rest)."""

    focal_relative: float = 0.015
    principal_fraction_of_width: float = 0.01
    radial: float = 0.05
    tangential: float = 0.002
    higher: float = 0.05

    def sigmas(self, intrinsics: Intrinsics) -> np.ndarray:
        """(4 + n_dist,) standard deviations of fx, fy, cx, cy (px) and the distortion."""
        K = intrinsics.K
        c = self.principal_fraction_of_width * intrinsics.width
        dist = [self.radial, self.radial, self.tangential, self.tangential]
        dist += [self.higher] * max(0, intrinsics.dist.size - 4)
        return np.array([self.focal_relative * K[0, 0], self.focal_relative * K[1, 1], c, c]
                        + dist[:intrinsics.dist.size])


FACTORY_INTRINSICS_PRIOR = IntrinsicsPrior()


@dataclass(frozen=True)
class Priors:
    """The priors of one solve, in physical units.

    Attributes:
        square_size_m, square_size_sigma_m: nominal square size and its one-sigma tolerance
            (sigma None: the square size is solved without a prior).
        intrinsics: the given intrinsics the prior is centred on (None: no intrinsics prior).
        intrinsics_sigma: (4 + n_dist,) their standard deviations (fx, fy, cx, cy px, dist).
    """

    square_size_m: float
    square_size_sigma_m: float | None = None
    intrinsics: Intrinsics | None = None
    intrinsics_sigma: np.ndarray | None = None


def global_prior_rows(priors: Priors | None, layout_intrinsics: Intrinsics, s0: float,
                      n_intr: int) -> tuple[np.ndarray, np.ndarray] | None:
    """``(prior_mean, prior_sigma)``, each (``StateIndex(n_intr).n_global``,), of the global
    parameters in the units of the parameter vector (:mod:`armcal.solver.state_index`: square
    size as a ratio to ``s0``, intrinsics scaled by the layout's own focal lengths); None when
    there is no prior."""
    if priors is None:
        return None
    ix = StateIndex(n_intr)
    mean = np.zeros(ix.n_global)
    sigma = np.full(ix.n_global, np.inf)
    if priors.square_size_sigma_m is not None:
        mean[ix.scale] = priors.square_size_m / s0
        sigma[ix.scale] = priors.square_size_sigma_m / s0
    if n_intr and priors.intrinsics is not None:
        given, base = priors.intrinsics, layout_intrinsics
        fx0, fy0 = base.K[0, 0], base.K[1, 1]
        scale = np.concatenate([[fx0, fy0, fx0, fy0], np.ones(n_intr - 4)])
        values = np.concatenate([[given.K[0, 0], given.K[1, 1], given.K[0, 2], given.K[1, 2]],
                                 given.dist])
        mean[ix.intrinsics] = values[:n_intr] / scale
        sigma[ix.intrinsics] = np.asarray(priors.intrinsics_sigma)[:n_intr] / scale
    if not np.any(np.isfinite(sigma)):
        return None
    return mean, sigma
