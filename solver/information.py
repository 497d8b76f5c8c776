"""Predicted information of robot poses at a current estimate, for choosing the next pose.

Each frame's information about the 13 global parameters is additive once its own robot pose
correction (6 parameters with their Gaussian prior) is marginalised out: a Schur complement of the
frame's (19, 19) information block. The predicted covariance of a set of frames is the inverse of
the sum; adding a candidate pose's block predicts how much it would shrink the camera's error.
The same model as :mod:`solver.cramer_rao`, evaluated at an estimate instead of the truth.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from armcal.core.transforms import rotvec_of
from armcal.solver.blas_threads import single_threaded
from armcal.solver.board import BoardSpec
from armcal.solver.cramer_rao import pose_bound
from armcal.solver.handeye import HandEye
from armcal.solver.problem import CalibrationProblem, Observation
from armcal.solver.residuals import make_layout, sparse_jacobian, start_vector
from armcal.solver.robot_sigma import RobotSigma
from armcal.solver.state_index import N_TRANSFORMS_AND_SCALE, StateIndex


@dataclass(frozen=True)
class NoiseModel:
    """Corner noise per coordinate (px) and robot pose noise per axis (m, rad)."""

    corner_sigma_px: float = 0.1
    robot_sigma_translation_m: float = 5e-5
    robot_sigma_rotation_rad: float = float(np.deg2rad(0.01))


def frame_information(model: HandEye, board: BoardSpec, T_base_tcp: np.ndarray,
                      corner_ids: np.ndarray, noise: NoiseModel) -> np.ndarray:
    """(13, 13) information one frame carries about the globals, pose correction marginalised.

    Corner pixels are predicted from ``model`` (the Jacobian does not depend on the residuals).
    """
    ids = np.asarray(corner_ids, dtype=np.int64)
    px = model.predict_corners(board, T_base_tcp, ids)
    ok = np.all(np.isfinite(px), axis=1)
    if ok.sum() < 4:
        return np.zeros((N_TRANSFORMS_AND_SCALE, N_TRANSFORMS_AND_SCALE))
    obs = Observation("candidate", T_base_tcp, ids[ok], px[ok])
    nominal = replace(board, square_size=model.square_size)  # tag targets keep their layout
    problem = CalibrationProblem(model.setup, nominal, model.intrinsics, (obs,))
    L = make_layout(problem, [0], sigma_px=noise.corner_sigma_px, corrections=True,
                    robot_sigma=RobotSigma(noise.robot_sigma_translation_m,
                                           noise.robot_sigma_rotation_rad))
    theta = start_vector(L, model.T_mount_camera, model.T_mount_board, model.square_size)
    with single_threaded():
        J = sparse_jacobian(L, theta).toarray()
    info = J.T @ J
    g, d = L.index.globals, L.index.correction(0)
    return info[g, g] - info[g, d] @ np.linalg.solve(info[d, d], info[d, g])


@dataclass(frozen=True)
class PredictedError:
    """Predicted 1-sigma errors of the camera-side transform: RMS position (mm), rotation (deg),
    and per-axis stds (parent frame axes)."""

    position_rms_mm: float
    rotation_rms_deg: float
    position_std_mm: np.ndarray
    rotation_std_deg: np.ndarray


def predicted_error(model: HandEye, information: np.ndarray,
                    fix_square_size: bool = False) -> PredictedError:
    """Camera-side error predicted from a (13, 13) total information matrix (inf when singular)."""
    keep = np.ones(N_TRANSFORMS_AND_SCALE, bool)
    if fix_square_size:
        keep[StateIndex.scale] = False
    sub = information[np.ix_(keep, keep)]
    if np.linalg.cond(sub) > 1e14:
        inf = np.full(3, np.inf)
        return PredictedError(np.inf, np.inf, inf, inf)
    C = np.zeros((N_TRANSFORMS_AND_SCALE, N_TRANSFORMS_AND_SCALE))
    C[np.ix_(keep, keep)] = np.linalg.inv(sub)
    cam = StateIndex.camera
    bound = pose_bound("camera", C[cam, cam], rotvec_of(model.T_mount_camera))
    return PredictedError(bound.position_rms_mm, bound.rotation_rms_deg, bound.position_std_mm,
                          bound.rotation_std_deg)


def rank_candidates(model: HandEye, board: BoardSpec, current: np.ndarray,
                    candidates: list[np.ndarray], noise: NoiseModel,
                    rotation_weight_mm_per_deg: float = 10.0) -> list[tuple[int, float]]:
    """Candidates (``T_base_tcp`` (4, 4) each) ranked by predicted camera error after adding
    them to ``current`` (13, 13) information: ``[(index, score), ...]`` best first. The score is
    position RMS (mm) + ``rotation_weight_mm_per_deg`` x rotation RMS (deg)."""
    ids = np.arange(board.n_corners)
    scored = []
    for k, T in enumerate(candidates):
        err = predicted_error(model, current + frame_information(model, board, T, ids, noise))
        scored.append((k, err.position_rms_mm + rotation_weight_mm_per_deg * err.rotation_rms_deg))
    return sorted(scored, key=lambda item: item[1])

