"""Cramer-Rao bound of a synthetic scene: the smallest covariance any unbiased estimator can reach.

From the Jacobian of the full model at the TRUTH: the 13 parameters (optionally the intrinsics),
plus six robot pose errors per frame with their Gaussian prior (sigma per axis), corners with
Gaussian noise of ``corner_sigma_px``. The information matrix ``J^T J`` (residuals in sigma units)
is inverted; the camera's block is reported as position (mm) and rotation (deg, small-angle
rotation about the axes of the camera's parent frame: base for eye-to-hand, tcp for eye-in-hand).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.solver.blas_threads import single_threaded
from armcal.solver.problem import CalibrationProblem
from armcal.solver.residuals import left_jacobian, make_layout, sparse_jacobian, start_vector
from armcal.solver.robot_sigma import RobotSigma
from armcal.solver.synthetic import SyntheticTruth


@dataclass(frozen=True)
class PoseBound:
    """Bound on one transform's error.

    Attributes:
        name: e.g. ``T_base_camera``.
        position_cov_mm2: (3, 3) translation covariance, mm^2, parent-frame axes.
        rotation_cov_deg2: (3, 3) small-angle rotation covariance, deg^2, parent-frame axes.
    """

    name: str
    position_cov_mm2: np.ndarray
    rotation_cov_deg2: np.ndarray

    @property
    def position_rms_mm(self) -> float:
        """sqrt(trace): the bound on the RMS position error (mm)."""
        return float(np.sqrt(np.trace(self.position_cov_mm2)))

    @property
    def rotation_rms_deg(self) -> float:
        """sqrt(trace): the bound on the RMS rotation error angle (deg)."""
        return float(np.sqrt(np.trace(self.rotation_cov_deg2)))

    @property
    def position_std_mm(self) -> np.ndarray:
        return np.sqrt(np.diag(self.position_cov_mm2))

    @property
    def rotation_std_deg(self) -> np.ndarray:
        return np.sqrt(np.diag(self.rotation_cov_deg2))


@dataclass(frozen=True)
class CramerRaoBound:
    """The bound for the camera-side (``camera``) and board-side (``board``) transforms, the
    square size std (m) and the full (n, n) covariance of the global parameters (layout of
    :mod:`solver.residuals`: rotation vectors, square size as a ratio to nominal)."""

    camera: PoseBound
    board: PoseBound
    square_size_std_m: float
    covariance: np.ndarray


def pose_bound(name: str, cov6: np.ndarray, rotvec: np.ndarray) -> PoseBound:
    """PoseBound from the (6, 6) covariance of ``[t (m), rotation vector (rad)]`` at
    ``rotvec``: the rotation vector block is mapped to a left (parent-frame) perturbation."""
    Jl = left_jacobian(rotvec)
    rot = Jl @ cov6[3:, 3:] @ Jl.T
    return PoseBound(name, cov6[:3, :3] * 1e6, rot * np.rad2deg(1.0) ** 2)


def cramer_rao_bound(problem: CalibrationProblem, truth: SyntheticTruth, frames=None,
                     free_intrinsics: bool = False, fix_square_size: bool = False
                     ) -> CramerRaoBound:
    """Bound for ``problem`` (restricted to observation indices ``frames``) at ``truth``.

    Noise levels are the truth's config: corner sigma (px), robot sigmas (m, rad)."""
    cfg = truth.config
    idx = list(range(len(problem.observations))) if frames is None else list(frames)
    L = make_layout(problem, idx, sigma_px=cfg.corner_sigma_px, corrections=True,
                    robot_sigma=RobotSigma(cfg.robot_sigma_translation_m,
                                           cfg.robot_sigma_rotation_rad),
                    refine_intrinsics=free_intrinsics).with_(intrinsics=truth.hand_eye.intrinsics)
    he = truth.hand_eye
    theta = start_vector(L, he.T_mount_camera, he.T_mount_board, he.square_size,
                         truth.delta[idx])
    ix = L.index
    with single_threaded():
        J = sparse_jacobian(L, theta)
        info = (J.T @ J).toarray()
        keep = np.ones(L.n_params, bool)
        if fix_square_size:
            keep[ix.scale] = False
        C = np.zeros_like(info)
        C[np.ix_(keep, keep)] = np.linalg.inv(info[np.ix_(keep, keep)])
    x_name, y_name = problem.setup.transform_names
    cam, board, g = ix.camera, ix.board, ix.globals
    return CramerRaoBound(pose_bound(x_name, C[cam, cam], theta[ix.camera_rotation]),
                          pose_bound(y_name, C[board, board], theta[ix.board_rotation]),
                          float(np.sqrt(C[ix.scale, ix.scale]) * L.s0), C[g, g])
