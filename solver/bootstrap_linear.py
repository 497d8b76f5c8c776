"""The bootstrap's default: every resample one Gauss-Newton step from the solution.

Re-solving each resample costs a full solve: a hundred of them took longer than the rest of the
pipeline (2.3 s for 25 frames, bench/bench_speed.py). The problem's structure makes a resample
cheap instead: with the pose corrections eliminated, every row of the reduced problem
belongs to one frame (its corners and its pose prior) or to the global priors, so each frame's
contribution to the normal equations, ``H_f = J_f^T J_f`` and ``g_f = J_f^T r_f``, is computed
once at the solution; a resample with frame counts ``w_f`` is the step
``delta = -(sum w_f H_f + H_prior)^-1 (sum w_f g_f + g_prior)``. That is the resample's solution
to first order (exact for a linear model), with the frames' actual misfit in ``g_f`` (like the
sandwich covariance, it sees a model mismatch the Jacobian covariance does not). Frames and
corners the main solve rejected stay out, as in the full bootstrap.

Measured against re-solving every resample (same resamples, realistic simulated cells with the
arm's kinematic error and factory intrinsics, 8 to 400 frames): the standard deviations agree to
0.5 % (8 frames) and better; it costs 0.01-0.05 s instead of 1-5 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.solver.fit import Fit
from armcal.solver.lsq import free_indices, residuals_and_jacobian
from armcal.solver.residuals import start_vector
from armcal.solver.robot_sigma import RobotSigma
from armcal.solver.segments import frame_gram, row_slots
from armcal.solver.state_index import StateIndex

#: Resamples with fewer distinct frames than this are checked for degeneracy (too few frames,
#: rotation about one axis) and left out like a failed re-solve; larger ones cannot be
#: degenerate when the whole set is not, and the check's pairwise rotations would grow as N^2.
DEGENERACY_CHECK_MAX_FRAMES = 40
#: Robot sigmas of a layout without pose corrections (they weigh nothing there).
UNUSED_ROBOT_SIGMA = RobotSigma(1.0, 1.0)


def _per_frame(rows_frame: np.ndarray, J: np.ndarray, r: np.ndarray, F: int):
    """Sums of J^T J (F, n, n) and J^T r (F, n) over the rows of each frame (rows sorted)."""
    if rows_frame.size == 0:
        return np.zeros((F, J.shape[1], J.shape[1])), np.zeros((F, J.shape[1]))
    slots = row_slots(rows_frame, F)
    return (frame_gram(J, J, rows_frame, F, slots),
            frame_gram(J, r[:, None], rows_frame, F, slots)[..., 0])


@dataclass(frozen=True)
class Linearised:
    """A solution's reduced problem linearised at the solution: per-frame normal equations.

    Attributes:
        layout: the residual layout of the solution's frames.
        theta: the solution's parameter vector (globals first, then pose corrections).
        gidx: indices of the free global parameters in ``theta``.
        H, g: (F, n, n) and (F, n) per-frame ``J^T J`` and ``J^T r`` (n free globals).
        Hp, gp: (n, n) and (n,) of the global prior rows.
    """

    layout: object
    theta: np.ndarray
    gidx: np.ndarray
    H: np.ndarray
    g: np.ndarray
    Hp: np.ndarray
    gp: np.ndarray

    def step(self, W: np.ndarray) -> np.ndarray:
        """(B, len(theta)) parameter vectors after one Gauss-Newton step for frame weights
        ``W`` (B, F) (a resample's counts, or 0/1 for a fold's training frames)."""
        F, n = self.H.shape[0], self.gidx.size
        HB = (W @ self.H.reshape(F, -1)).reshape(-1, n, n) + self.Hp
        gB = W @ self.g + self.gp
        step = -np.linalg.pinv(HB, hermitian=True) @ gB[..., None]           # (B, n, 1)
        out = np.tile(self.theta, (W.shape[0], 1))
        out[:, self.gidx] += step[..., 0]
        return out


def linearise(problem, result: Fit) -> Linearised:
    """The result's problem linearised at its solution (its frames, masks, costs, priors)."""
    from armcal.solver.refine import build_layout

    opt, he = result.options, result.hand_eye
    robust = opt.cost == "robust"
    frames = list(result.frame_indices)
    masks = dict(zip(frames, result.point_masks, strict=True))
    L = build_layout(problem, frames, masks, opt, result.corner_sigma_weight_px,
                     result.robot_sigma or UNUSED_ROBOT_SIGMA, he.intrinsics, robust,
                     result.priors, result.intrinsics_refined)
    theta = start_vector(L, he.T_mount_camera, he.T_mount_board, he.square_size,
                         result.corrections_theta if robust else None)
    gidx = free_indices(L, opt.fix_square_size, not opt.refine_k3)
    r, J = residuals_and_jacobian(L, theta, gidx, opt.loss if robust else None, opt.loss_scale)
    P, F = L.n_points, L.n_frames
    nd = 6 * F if L.corrections else 0
    H, g = _per_frame(np.repeat(L.frame_index, 2), J[:2 * P], r[:2 * P], F)
    if nd:
        Hd, gd = _per_frame(np.repeat(np.arange(F), 6), J[2 * P:2 * P + nd],
                            r[2 * P:2 * P + nd], F)
        H, g = H + Hd, g + gd
    Jp, rp = J[2 * P + nd:], r[2 * P + nd:]
    return Linearised(L, theta, gidx, H, g, Jp.T @ Jp, Jp.T @ rp)


def one_step_resamples(problem, result: Fit, samples: list[np.ndarray]
                       ) -> np.ndarray:
    """(B, 13) parameters ``[t_X, r_X, t_Y, r_Y, s (m)]`` (``StateIndex.transforms_and_scale``)
    of every resample (indices into the result's used frames), one Gauss-Newton step each from
    the solution; NaN rows for resamples whose frames are degenerate."""
    lin = linearise(problem, result)
    F = lin.H.shape[0]
    W = np.array([np.bincount(s, minlength=F) for s in samples], float)      # (B, F)
    out = lin.step(W)[:, StateIndex.transforms_and_scale].copy()
    out[:, StateIndex.scale] *= lin.layout.s0
    out[_degenerate(problem, list(result.frame_indices), samples)] = np.nan
    return out


def one_step_models(problem, result: Fit, train: list[np.ndarray]) -> list:
    """The HandEye (transforms, square size, intrinsics) of one Gauss-Newton step from the
    solution without the frames outside each ``train`` (positions in the result's used
    frames): a fold's solution to first order, for cross-validation."""
    from armcal.solver.handeye import HandEye
    from armcal.solver.residuals import intrinsics_of, transforms_of

    lin = linearise(problem, result)
    F = lin.H.shape[0]
    W = np.zeros((len(train), F))
    for b, frames in enumerate(train):
        W[b, np.asarray(frames, int)] = 1.0
    models = []
    for theta in lin.step(W):
        X, Y = transforms_of(theta)
        models.append(HandEye(result.setup, X, Y, float(theta[StateIndex.scale] * lin.layout.s0),
                              intrinsics_of(lin.layout, theta)))
    return models


def _degenerate(problem, frames: list[int], samples: list[np.ndarray]) -> np.ndarray:
    """(B,) True for the resamples whose distinct frames cannot determine the transforms."""
    from armcal.solver.observability import degenerate_subsets

    small = [b for b, sample in enumerate(samples)
             if len(set(sample.tolist())) < DEGENERACY_CHECK_MAX_FRAMES]
    bad = np.zeros(len(samples), bool)
    if small:
        bad[small] = degenerate_subsets(problem, [[frames[k] for k in samples[b].tolist()]
                                                  for b in small])
    return bad
