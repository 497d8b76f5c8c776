"""Refinement of the unknowns (two transforms, square size, optionally the intrinsics) over every
corner of every frame (docs/method.md, "Cost" and "Robot error").

``solve(problem, options) -> Fit`` (:class:`~armcal.solver.fit.Fit`; its diagnostics are
:func:`armcal.solver.analysis.analyse`'s) runs: pre-solve observability checks, PnP and the
closed-form start, then the chosen cost:

- ``robust`` (default): a least-squares start with robot poses exact, then robust least squares
  (Huber on corners, in corner sigmas) with a per-frame robot pose correction under a Gaussian
  prior (the arm preset's absolute accuracy). The arm's error level is estimated from the data
  (variance components, robust) BEFORE outlier rejection, so that a wrong prior cannot turn a
  smooth pose error into rejected corners; frames far beyond the others are then rejected and
  classified, corners beyond a threshold too (capped per frame and overall); intrinsics are
  freed (under their prior, when given) once rejection has settled; the level is re-estimated
  on the kept frames.
- ``trimmed``: the method's trimmed RMS (worst 20 % of corners dropped), robot poses exact.
- ``plain``: least squares, robot poses exact, nothing rejected (the benchmark's baseline).

The square size always carries its tolerance prior (unless fixed); given intrinsics carry the
factory prior when refined (:mod:`armcal.solver.priors`).
"""

from __future__ import annotations

import numpy as np

from armcal.solver.blas_threads import single_threaded
from armcal.solver.fit import CornerNote, Fit, FrameNote
from armcal.solver.fit_builder import build_fit
from armcal.solver.initial_guess import InitialGuess, initial_guess
from armcal.solver.lsq import LsqRun, fit, fit_trimmed, free_indices
from armcal.solver.observability import check_problem
from armcal.solver.priors import DEFAULT_SQUARE_TOLERANCE, Priors, global_prior_rows
from armcal.solver.problem import CalibrationProblem, SolveOptions
from armcal.solver.rejection import find_outliers, frame_reasons, pose_scores
from armcal.solver.residuals import (
    Layout,
    corrections_of,
    evaluate,
    intrinsics_of,
    make_layout,
    start_vector,
    transforms_of,
)
from armcal.solver.robot_error import estimate_robot_sigma
from armcal.solver.robot_sigma import RobotSigma

MIN_CORNERS = 6
REJECTION_ROUNDS = 4     # rounds that may reject frames / corners (each then re-solved)
SIGMA_ROUNDS = 6         # robot sigma re-estimation rounds per stage
#: Convergence tolerance (the optimiser's ftol and xtol) of the fits before the last stage: they
#: only choose the arm's level and the outliers, both judged on scales of percent and sigma; the
#: last stage starts from them and converges to FINAL_TOL.
STAGE_TOL = 1e-6
FINAL_TOL = 1e-10


def make_priors(problem: CalibrationProblem, opt: SolveOptions) -> Priors:
    """The square-size prior (nominal, tolerance) and, with ``opt.intrinsics_prior``, the
    given intrinsics' prior."""
    s0 = problem.board.square_size
    tol = opt.square_size_tolerance or problem.board.square_size_tolerance \
        or DEFAULT_SQUARE_TOLERANCE
    sigma_s = None if opt.fix_square_size else tol * s0
    if opt.refine_intrinsics and opt.intrinsics_prior is not None:
        return Priors(s0, sigma_s, problem.intrinsics,
                      opt.intrinsics_prior.sigmas(problem.intrinsics))
    return Priors(s0, sigma_s)


def build_layout(problem, frames, masks, opt: SolveOptions, sigma_px, robot_sigma: RobotSigma,
                 intr, corrections, priors: Priors | None,
                 refine_intrinsics: bool | None = None) -> Layout:
    """The residual layout of ``frames`` (observation indices; ``masks[i]`` the kept corners)
    at camera model ``intr``, robot pose sigmas ``robot_sigma``, with or without corrections."""
    refine = opt.refine_intrinsics if refine_intrinsics is None else refine_intrinsics
    L = make_layout(problem, frames, [masks[i] for i in frames], sigma_px=sigma_px,
                    refine_intrinsics=refine, corrections=corrections,
                    robot_sigma=robot_sigma).with_(intrinsics=intr)
    rows = global_prior_rows(priors, intr, L.s0, L.n_intr)
    return L if rows is None else L.with_(prior_mean=rows[0], prior_sigma=rows[1])


class _Run:
    """The state of one robust solve between rounds: frames, masks, the current estimate."""

    def __init__(self, problem: CalibrationProblem, opt: SolveOptions, guess: InitialGuess,
                 priors: Priors):
        self.problem, self.opt, self.guess, self.priors = problem, opt, guess, priors
        self.frames = list(guess.usable_frames)
        self.n_start = len(self.frames)
        self.masks = {i: np.ones(problem.observations[i].corner_ids.size, bool)
                      for i in self.frames}
        self.rej_frames = [FrameNote(fid, why) for fid, why in guess.rejected_frames]
        self.rej_points: list[CornerNote] = []
        self.outlier_stats: list = []
        self.sigma_px = opt.corner_sigma_px or max(guess.corner_sigma_px, 1e-3)
        self.robot_sigma = opt.robot_sigma
        self.X, self.Y = guess.T_mount_camera, guess.T_mount_board
        self.s, self.intr = guess.square_size, problem.intrinsics
        self.delta = {i: np.zeros(6) for i in self.frames}
        self.free_intr = opt.cost != "robust" and opt.refine_intrinsics
        self.nfev = self.iters = 0
        self.sigma_limited = False
        self.robust_prior = False  # the pose prior is robust until rejection has settled
        self.tol = STAGE_TOL

    def layout(self, corrections: bool) -> Layout:
        return build_layout(self.problem, self.frames, self.masks, self.opt, self.sigma_px,
                            self.robot_sigma, self.intr, corrections, self.priors, self.free_intr)

    def gidx(self, L: Layout) -> np.ndarray:
        return free_indices(L, self.opt.fix_square_size, not self.opt.refine_k3)

    def fit(self, corrections: bool = True, loss: str | None = "robust") -> tuple[Layout, LsqRun]:
        L = self.layout(corrections)
        d0 = np.array([self.delta[i] for i in self.frames]) if corrections else None
        theta0 = start_vector(L, self.X, self.Y, self.s, d0)
        kind = self.opt.loss if loss == "robust" else loss
        f = fit(L, theta0, self.gidx(L), kind, self.opt.loss_scale, self.opt.max_nfev,
                robust_prior=self.robust_prior and corrections, tol=self.tol)
        self.nfev, self.iters = self.nfev + f.nfev, self.iters + f.iterations
        self.X, self.Y = transforms_of(f.theta)
        self.s = float(f.theta[L.index.scale] * L.s0)
        self.intr = intrinsics_of(L, f.theta)
        if corrections:
            self.delta.update(zip(self.frames, corrections_of(L, f.theta), strict=True))
        return L, f

    def estimate_sigma(self, L: Layout, f: LsqRun, robust: bool) -> bool:
        """Re-estimate the robot sigmas from fit ``f``; True when they changed (> 3 %)."""
        d_prime = f.theta[L.index.corrections].reshape(-1, 6)
        est = estimate_robot_sigma(d_prime, f.delta_cov_diag, L.robot_sigma,
                                   self.opt.robot_sigma, robust=robust)
        self.sigma_limited = est.limited
        old, new = self.robot_sigma, est.sigma
        changed = not np.allclose((new.translation_m, new.rotation_rad),
                                  (old.translation_m, old.rotation_rad), rtol=0.03)
        self.robot_sigma = new
        return changed

    def settle_sigma(self, L: Layout, f: LsqRun, robust: bool) -> tuple[Layout, LsqRun]:
        for _ in range(SIGMA_ROUNDS):
            if not self.estimate_sigma(L, f, robust):
                break
            L, f = self.fit()
        return L, f

    def reject(self, L: Layout, f: Fit) -> bool:
        """Apply one round of rejections; True when something was rejected."""
        n_total = sum(self.problem.observations[i].corner_ids.size for i in self.frames)
        rej = find_outliers(L, evaluate(L, f.theta), self.frames, self.opt, self.n_start,
                            n_total, len(self.rej_points),
                            pose_scores(L, f.theta, f.delta_cov_diag))
        if not rej:
            return False
        for i, z, med, rms in rej.frames:
            self.frames.remove(i)
            self.outlier_stats.append((i, z, med, rms))
        for i, cid, rp in rej.points:
            self.masks[i] = self.masks[i] & (self.problem.observations[i].corner_ids != cid)
            self.rej_points.append(rp)
        need = min(MIN_CORNERS, self.problem.board.n_corners)  # a single tag has 4
        for i in [i for i in self.frames if self.masks[i].sum() < need]:
            self.frames.remove(i)
            self.rej_frames.append(FrameNote(self.problem.observations[i].frame_id,
                                                 f"fewer than {need} corners left after "
                                                 "rejection"))
        check_problem(self.problem, frames=self.frames)
        return True


def _robust(run: _Run) -> tuple[Layout, LsqRun]:
    opt = run.opt
    run.fit(corrections=False, loss=None)             # robot poses exact: a good start
    run.robust_prior = True                           # a pose 20 mm off must not pull it
    L, f = run.fit()
    if opt.estimate_robot_sigma:                      # the arm's level BEFORE any rejection
        L, f = run.settle_sigma(L, f, robust=True)
    for _ in range(REJECTION_ROUNDS):
        if not run.reject(L, f):
            break
        L, f = run.fit()
        if opt.estimate_robot_sigma:
            L, f = run.settle_sigma(L, f, robust=True)
    run.robust_prior = False                          # rejection settled: the Gaussian model
    run.tol = FINAL_TOL                               # converged from here on
    if opt.refine_intrinsics:                         # and the camera model freed
        run.free_intr = True
    L, f = run.fit()
    if opt.estimate_robot_sigma:                      # pooled estimate on the kept frames
        L, f = run.settle_sigma(L, f, robust=False)
    run.rej_frames += frame_reasons(run.problem, f.theta, run.guess, run.outlier_stats,
                                    run.sigma_px)
    return L, f


def solve(problem: CalibrationProblem, options: SolveOptions | None = None,
          guess: InitialGuess | None = None) -> Fit:
    """Calibrate: the two transforms and the square size that best explain every corner.

    Raises :class:`~armcal.core.errors.DegenerateDataError` when the data cannot determine
    them. BLAS runs on one thread inside (:mod:`armcal.solver.blas_threads`)."""
    with single_threaded():
        return _solve(problem, options, guess)


def _solve(problem: CalibrationProblem, options: SolveOptions | None,
           guess: InitialGuess | None) -> Fit:
    opt = options or SolveOptions()
    check_problem(problem)  # degenerate data refused before anything is solved
    guess = guess or initial_guess(problem)
    run = _Run(problem, opt, guess, make_priors(problem, opt))
    rows = None
    if opt.cost == "robust":
        L, f = _robust(run)
    else:
        L = run.layout(corrections=False)
        theta0 = start_vector(L, run.X, run.Y, run.s)
        if opt.cost == "trimmed":
            f, keep, _ = fit_trimmed(L, theta0, run.gidx(L), opt.trim_fraction,
                                     max_nfev=opt.max_nfev)
            for p in np.flatnonzero(~keep):
                k = int(L.frame_index[p])
                run.rej_points.append(CornerNote(
                    L.frame_ids[k], int(L.corner_ids[p]),
                    f"among the worst {opt.trim_fraction:.0%} of corners (trimmed cost)"))
            rows = np.flatnonzero(np.repeat(keep, 2))
        else:
            f = fit(L, theta0, run.gidx(L), None, max_nfev=opt.max_nfev)
        run.nfev, run.iters = f.nfev, f.iterations
    return build_fit(problem, opt, guess, L, f, rows, run)
