"""The arm's common-mode error floor in the error bars (docs/method.md, "Uncertainty").

Kinematic errors are smooth in the pose: nearby poses share most of them, no data from the arm
can see that shared part, and it moves the calibration with it. :func:`floor_of` sizes it (m,
rad per axis); :func:`floor_covariance` turns it into the covariance it adds to the two
transforms. Pure functions.
"""

from __future__ import annotations

import numpy as np

from armcal.core.frames import Setup
from armcal.solver.fit import Fit
from armcal.solver.priors import robot_preset
from armcal.solver.state_index import N_TRANSFORMS_AND_SCALE, StateIndex


def parent_frame_of(name: str) -> str:
    """The parent frame of a transform name: "base" for "T_base_camera"."""
    return name.split("_")[1]


MIN_LEVER_M = 0.3  #: shortest base-to-work-area distance (m) in the floor's angle rule


def floor_of(result: Fit) -> tuple[float, float] | None:
    """The arm's common-mode error floor (m, rad per axis), robust cost only.

    Kinematic errors are smooth in the pose: nearby poses share most of them, the data cannot
    see that shared part, and it moves the calibration with it. Its size is not measurable, so
    the floor is the larger of the arm preset's absolute accuracy and the level the frames show,
    in so far as the frames show an error beyond the arm's repeatability: weight
    ``w = clip((sigma / repeatability - 2) / 2, 0, 1)`` (0 for an arm that performs within twice
    its repeatability, as a kinematically calibrated one or an exact simulation does: the
    estimate of sigma scatters by about 25 % with 12-20 frames; 1 from four times it) between
    ``sqrt(sigma^2 - repeatability^2)`` and ``max(sigma, preset)``. The angle is then at least
    the position part over the distance r from the base to the work area (>= ``MIN_LEVER_M``):
    a tool position error comes mostly from joint offsets, which turn the tool (and all that is
    calibrated from it) by about the error over r, whatever the per-frame rotation level shows.
    Returns (m, rad) per axis."""
    level = result.robot_sigma or result.arm_level
    if level is None:
        return None
    preset = robot_preset(result.options.robot_model)
    out = []
    for sigma, rep, absolute in (
            (level.translation_m, preset.repeatability_m, preset.translation_m),
            (level.rotation_rad, preset.repeatability_rad, preset.rotation_rad)):
        w = float(np.clip((sigma / rep - 2.0) / 2.0, 0.0, 1.0))
        beyond = float(np.sqrt(max(sigma ** 2 - rep ** 2, 0.0)))
        out.append((1 - w) * beyond + w * max(sigma, absolute))
    if result.tcp_centre_m is not None:
        lever = max(float(np.linalg.norm(result.tcp_centre_m)), MIN_LEVER_M)
        out[1] = max(out[1], out[0] / lever)
    return out[0], out[1]


def floor_covariance(params13: np.ndarray, setup, floor: tuple[float, float],
                     tcp_centre: np.ndarray | None) -> np.ndarray:
    """(13, 13) covariance that a common-mode arm error of ``floor`` (m, rad per axis) adds to
    the two transforms (the small-angle axes of :mod:`armcal.solver.uncertainty`).

    The shared error acts as a small rigid motion of the frame each transform is expressed in,
    about the place the arm worked: for a transform in the base frame, the mean tool position
    of the frames (``tcp_centre``, (3,) m); for one in the tcp frame, the TCP itself. A point
    ``d`` from that pivot moves by ``delta_t + delta_phi x d``: translation covariance
    ``sigma_t^2 I + sigma_r^2 (|d|^2 I - d d^T)``, rotation ``sigma_r^2 I``; a camera a metre from
    the work area thus inherits the arm's angular error times a metre."""
    st, sr = floor
    ix = StateIndex
    add = np.zeros((N_TRANSFORMS_AND_SCALE, N_TRANSFORMS_AND_SCALE))
    for name, sl in zip(Setup(setup).transform_names, (ix.camera, ix.board), strict=True):
        t = np.asarray(params13[sl][:3], float)
        pivot = np.zeros(3) if parent_frame_of(name) == "tcp" or tcp_centre is None \
            else np.asarray(tcp_centre, float)
        d = t - pivot
        block = np.zeros((6, 6))
        block[:3, :3] = st ** 2 * np.eye(3) + sr ** 2 * (d @ d * np.eye(3) - np.outer(d, d))
        block[3:, 3:] = sr ** 2 * np.eye(3)
        add[sl, sl] = block
    return add
