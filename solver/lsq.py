"""Least-squares engines on a :class:`~solver.residuals.Layout` (Levenberg-Marquardt,
:mod:`armcal.solver.lm`; scipy's ``least_squares`` when that does not converge).

- :func:`fit` minimises ``sum(loss(corner residuals)) + |delta'|^2`` over the free global
  parameters (13 [+ intrinsics]). With per-frame robot pose corrections, they are eliminated per
  frame inside the residual function (variable projection, the Schur complement of bundle
  adjustment): for the current global parameters every frame's six corrections are solved by a
  few vectorised (all frames at once) Gauss-Newton / IRLS steps, and the Jacobian handed to
  the optimiser is the projected one ``J_g - J_d H_d^-1 J_d^T W J_g``. The minimiser is the
  minimiser of the full problem (the gradient is exact at the inner optimum); the optimiser
  then works on a (rows x 13) matrix per iteration, where the full 13 + 6F problem cost ~50 ms
  per factorisation.
- :func:`fit_trimmed` minimises the method's trimmed RMS (best ``1 - trim`` share of corners) by
  concentration steps: select the best corners, least-squares fit them, repeat until the
  selection is stable; every step lowers the trimmed cost, and at the end the selection is the
  best share at the solution, so the result is a local minimum of the trimmed cost itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.solver.blas_threads import single_threaded
from armcal.solver.lm import levenberg_marquardt
from armcal.solver.residuals import Layout, corner_errors_px, evaluate
from armcal.solver.robot_error import delta_covariance_diagonal
from armcal.solver.segments import blocks, frame_gram, row_slots, unblock


@dataclass(frozen=True)
class LsqRun:
    """Outcome of one engine run.

    Attributes:
        theta: full parameter vector at the solution (layout of :mod:`solver.residuals`).
        converged: the optimiser reported convergence (status > 0).
        message: the optimiser's message.
        nfev, iterations: function and Jacobian evaluations of the outer solve.
        initial_cost, final_cost: ``0.5 * sum(rho(r^2))`` at the start and the end.
        jacobian: (n_residuals, n_free) Jacobian of the reduced problem at the solution, rows
            scaled by ``sqrt(IRLS weight)``; ``jacobian.T @ jacobian`` is the information
            matrix of the free global parameters with the corrections marginalised.
        weights: (2P,) IRLS weights of the corner residual coordinates at the solution.
        delta_cov_diag: (F, 6) diagonal of the posterior covariance of every frame's
            correction ``delta'`` (prior-sigma units), or None without corrections (or without
            the final Jacobian).
    """

    theta: np.ndarray
    converged: bool
    message: str
    nfev: int
    iterations: int
    initial_cost: float
    final_cost: float
    jacobian: np.ndarray
    weights: np.ndarray
    delta_cov_diag: np.ndarray | None = None


def solve_blocks(H: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``H[k]^-1 b[k]`` for (F, 6, 6) symmetric positive semi-definite blocks ``H`` and
    (F, 6, m) right-hand sides ``b``. The Gauss-Newton blocks are positive definite in exact
    arithmetic (the pose prior adds its weight on the diagonal), but at a trial point far off the
    solution (a mispaired pose, wild intrinsics) their entries span so many orders of magnitude
    that a block is singular in floating point; those blocks get a damping of 1e-9 times their
    largest diagonal entry, which changes nothing the outer solver keeps (it rejects such trial
    points by their cost)."""
    try:
        return np.linalg.solve(H, b)
    except np.linalg.LinAlgError:
        scale = np.maximum(np.abs(np.diagonal(H, axis1=1, axis2=2)).max(axis=1), 1e-300)
        damped = H + (1e-9 * scale)[:, None, None] * np.eye(H.shape[1])
        try:
            return np.linalg.solve(damped, b)
        except np.linalg.LinAlgError:
            return np.linalg.pinv(damped, hermitian=True) @ b


def robust_weights(r: np.ndarray, loss: str | None, c: float) -> np.ndarray:
    """IRLS weights ``rho'(r^2 / c^2)`` of residuals ``r`` (sigma units) for scipy's ``loss``."""
    if loss is None or loss == "linear":
        return np.ones_like(r)
    z = (r / c) ** 2
    if loss == "huber":
        return np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1.0)))
    if loss == "soft_l1":
        return 1.0 / np.sqrt(1.0 + z)
    if loss == "cauchy":
        return 1.0 / (1.0 + z)
    raise ValueError(f"unsupported loss {loss!r}")


def _scipy_loss(n_robust: int, loss: str | None, c: float):
    """Callable loss for scipy: ``loss`` (scale ``c``) on the first ``n_robust`` rows, linear on
    the rest (the Gaussian robot pose priors)."""
    def rho(z):
        out = np.empty((3, z.size))
        out[0], out[1], out[2] = z, 1.0, 0.0
        zc = z[:n_robust] / c**2
        if loss == "huber":
            lin = zc <= 1.0
            sq = np.sqrt(np.maximum(zc, 1.0))
            r0, r1, r2 = np.where(lin, zc, 2 * sq - 1), np.where(lin, 1.0, 1 / sq), np.where(
                lin, 0.0, -0.5 / sq**3)
        elif loss == "soft_l1":
            t = 1.0 + zc
            r0, r1, r2 = 2 * (np.sqrt(t) - 1), t**-0.5, -0.5 * t**-1.5
        elif loss == "cauchy":
            t = 1.0 + zc
            r0, r1, r2 = np.log1p(zc), 1 / t, -1 / t**2
        else:
            raise ValueError(f"unsupported loss {loss!r}")
        out[0, :n_robust], out[1, :n_robust], out[2, :n_robust] = c**2 * r0, r1, r2 / c**2
        return out
    return rho


class _Reduced:
    """Residuals and projected Jacobian of the problem with the corrections eliminated."""

    def __init__(self, layout: Layout, theta0: np.ndarray, gidx: np.ndarray, loss, c: float,
                 robust_prior: bool = False):
        self.L, self.theta, self.gidx, self.loss, self.c = layout, theta0.copy(), gidx, loss, c
        self.robust_prior = robust_prior and loss not in (None, "linear")
        corrections = layout.index.corrections
        self.didx = np.arange(corrections.start, corrections.stop)
        F = layout.n_frames
        self.row_frame = np.repeat(layout.frame_index, 2)
        self.row_slots = row_slots(self.row_frame, F)
        self.key = None
        self.lin = None          # (g, delta', S) of the last Jacobian, to predict delta'(g)
        self.at_inner = None     # (D_global, D_delta) at the last inner solution

    def _inner(self, g: np.ndarray) -> None:
        key = g.tobytes()
        if key == self.key:
            return
        theta = self.theta.copy()
        theta[self.gidx] = g
        if self.lin is not None:
            g0, d0, S = self.lin
            theta[self.didx] = d0 + (S @ (g - g0)[:, None]).ravel() if S is not None else d0
        F = self.L.n_frames
        for _ in range(30):
            r, _, Dd = evaluate(self.L, theta, jacobian="delta")
            rc = r[:2 * self.L.n_points]
            w = robust_weights(rc, self.loss, self.c)
            WDd = w[:, None] * Dd
            d = theta[self.didx].reshape(F, 6)
            wp = self.prior_weights(d)
            H = self._frame_sum(WDd, Dd) + wp[:, :, None] * np.eye(6)
            b = self._frame_sum(WDd, rc[:, None])[..., 0] + wp * d
            step = solve_blocks(H, b[..., None])[..., 0]
            theta[self.didx] -= step.ravel()
            if np.max(np.abs(step)) < 1e-3:
                # Gauss-Newton on a nearly linear inner problem: after a step this small the
                # remaining error is ~1e-6 sigma
                break
        # the residuals at the final delta', with the Jacobian: the optimizer asks for it at
        # every point it accepts (nearly all), and it costs less here than in a second pass
        r, Dg, Dd = evaluate(self.L, theta, jacobian=True)
        self.key, self.theta, self.r, self.blocks = key, theta, r, None
        self.at_inner = (Dg, Dd)

    def _frame_sum(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """(F, 6, m): per frame, the sum over its corner rows of ``A[r]^T B[r]`` for (2P, 6)
        ``A`` and (2P, m) ``B`` (batched, :func:`armcal.solver.segments.frame_gram`)."""
        return frame_gram(A, B, self.row_frame, self.L.n_frames, self.row_slots)

    def prior_weights(self, d: np.ndarray) -> np.ndarray:
        """(F, 6) IRLS weights of the pose prior rows: 1 (Gaussian prior), or the robust loss's
        when ``robust_prior`` (a pose far off the arm's level then costs linearly, so that it
        cannot pull the solution before outlier rejection has found it)."""
        if not self.robust_prior:
            return np.ones_like(d)
        return robust_weights(d, self.loss, self.c)

    def _blocks(self):
        """Jacobian blocks and inner normal matrices at the current inner solution."""
        if self.blocks is None:
            Dg, Dd = self.at_inner
            w = robust_weights(self.r[:2 * self.L.n_points], self.loss, self.c)
            WDd = w[:, None] * Dd
            wp = self.prior_weights(self.theta[self.didx].reshape(-1, 6))
            H = self._frame_sum(WDd, Dd) + wp[:, :, None] * np.eye(6)
            self.blocks = (Dg, Dd, w, H)
        return self.blocks

    def _times_frame(self, Dd: np.ndarray, S: np.ndarray) -> np.ndarray:
        """(2P, n): every corner row of ``Dd`` (2P, 6) times its frame's (6, n) block of ``S``
        (F, 6, n), as one batched product of per-frame row blocks."""
        longest, slots = self.row_slots
        F = self.L.n_frames
        out = blocks(Dd, F, longest, slots) @ S                      # (F, longest, n)
        return unblock(out, slots)

    def fun(self, g: np.ndarray) -> np.ndarray:
        self._inner(g)
        return self.r

    def delta_cov_diag(self, g: np.ndarray, S: np.ndarray) -> np.ndarray:
        """(F, 6) posterior variances of every ``delta'`` given the Schur complement ``S``
        (n_free, n_free) of the free global parameters at ``g``."""
        self._inner(g)
        Dg, Dd, w, H = self._blocks()
        B = self._frame_sum(Dd, w[:, None] * Dg[:, self.gidx])
        return delta_covariance_diagonal(H, B, S)

    def jac(self, g: np.ndarray, full: bool = False) -> np.ndarray:
        """Projected Jacobian (n_residuals, n_free); all global columns when ``full``."""
        self._inner(g)
        cols = slice(None) if full else self.gidx
        Dg, Dd, w, H = self._blocks()
        Dg = Dg[:, cols]
        B = self._frame_sum(Dd, w[:, None] * Dg)                     # (F, 6, n)
        S = -solve_blocks(H, B)                                      # d delta' / d g (F, 6, n)
        Jc = Dg + self._times_frame(Dd, S)
        if not full:
            self.lin = (g.copy(), self.theta[self.didx].copy(), S.reshape(-1, S.shape[2]))
        gcols = self.gidx if not full else np.arange(Dg.shape[1])
        return np.vstack([Jc, S.reshape(-1, S.shape[2]), self.L.prior_jacobian(gcols)])


class _Direct:
    """Residuals and Jacobian of a problem without corrections (optionally a subset of the
    residual rows: corner rows and prior rows alike)."""

    def __init__(self, layout: Layout, theta0: np.ndarray, gidx: np.ndarray, rows=None):
        self.L, self.theta, self.gidx, self.rows = layout, theta0.copy(), gidx, rows

    def _full(self, g):
        theta = self.theta.copy()
        theta[self.gidx] = g
        return theta

    def fun(self, g):
        r = evaluate(self.L, self._full(g))
        return r if self.rows is None else r[self.rows]

    def jac(self, g, full: bool = False):
        Dg = evaluate(self.L, self._full(g), jacobian=True)[1]
        cols = np.arange(Dg.shape[1]) if full else self.gidx
        J = np.vstack([Dg[:, cols], self.L.prior_jacobian(cols)])
        return J if self.rows is None else J[self.rows]


def free_indices(layout: Layout, fix_square_size: bool, fix_k3: bool = False) -> np.ndarray:
    """Indices of the free global parameters in ``theta`` (13 [+ intrinsics], s optional;
    ``fix_k3`` holds the third radial coefficient when intrinsics are refined)."""
    ix = layout.index
    idx = np.arange(ix.n_global)
    keep = np.ones(idx.size, bool)
    if fix_square_size:
        keep[ix.scale] = False
    if fix_k3 and ix.k3 is not None:
        keep[ix.k3] = False
    return idx[keep]


def fit(layout: Layout, theta0: np.ndarray, gidx: np.ndarray, loss: str | None = None,
        loss_scale: float = 3.0, max_nfev: int = 100, rows=None, jacobian: bool = True,
        tol: float = 1e-10, robust_prior: bool = False) -> LsqRun:
    """Minimise over ``theta[gidx]`` from ``theta0`` (corrections eliminated when the layout
    has them). ``loss`` applies to corner rows (and, with ``robust_prior``, to the pose prior
    rows too), ``loss_scale`` in sigma units; ``rows``
    restricts a layout without corrections to a subset of residual rows. ``jacobian=False``
    skips the final Jacobian (the fit's ``jacobian`` is then None). ``tol`` is the optimiser's
    ``ftol`` and ``xtol`` (``gtol`` is 100 x ``tol``; :mod:`armcal.solver.lm`)."""
    if layout.corrections:
        model = _Reduced(layout, theta0, gidx, loss, loss_scale, robust_prior)
    else:
        model = _Direct(layout, theta0, gidx, rows)
    n_robust = 2 * layout.n_points if rows is None else int(np.sum(
        np.asarray(rows) < 2 * layout.n_points))
    if layout.corrections and model.robust_prior:
        n_robust += 6 * layout.n_frames
    kw = {} if loss in (None, "linear") else {"loss": _scipy_loss(n_robust, loss, loss_scale)}
    with single_threaded():
        r0 = model.fun(theta0[gidx])
        res = levenberg_marquardt(model.fun, model.jac, theta0[gidx], kw.get("loss"), ftol=tol,
                                  xtol=tol, gtol=100 * tol, max_nfev=max_nfev)
        if res.status == 0:
            # not converged in max_nfev evaluations: scipy's trust-region method from there
            # (never seen on the benches; kept for problems harder than they are)
            from scipy.optimize import least_squares

            res = least_squares(model.fun, res.x, jac=model.jac, method="trf",
                                tr_solver="exact", x_scale="jac", ftol=tol, xtol=tol,
                                gtol=100 * tol, max_nfev=max_nfev, **kw)
    g = res.x
    r = model.fun(g)
    J = model.jac(g) if jacobian else None
    n_c = n_robust
    w = robust_weights(r[:n_c], loss, loss_scale)
    sw = np.concatenate([np.sqrt(w), np.ones(r.size - n_c)])
    theta = model.theta.copy() if layout.corrections else model._full(g)
    theta[gidx] = g
    cost = _scipy_loss(n_c, loss, loss_scale) if kw else None
    c0 = 0.5 * float(np.sum(cost(r0**2)[0]) if cost else np.sum(r0**2))
    c1 = 0.5 * float(np.sum(cost(r**2)[0]) if cost else np.sum(r**2))
    Jw = None if J is None else J * sw[:, None]
    cov_d = None
    if Jw is not None and layout.corrections:
        cov_d = model.delta_cov_diag(g, Jw.T @ Jw)
    return LsqRun(theta, bool(res.status > 0), str(res.message), int(res.nfev), int(res.njev or 0),
               c0, c1, Jw, w, cov_d)


def trimmed_rms(errors_px: np.ndarray, trim: float) -> float:
    """The method's cost (docs/method.md): root mean square of the best ``1 - trim`` share of
    corner distances."""
    e = np.sort(np.asarray(errors_px, float))
    keep = max(1, int(round((1.0 - trim) * e.size)))
    return float(np.sqrt(np.mean(e[:keep] ** 2)))


def fit_trimmed(layout: Layout, theta0: np.ndarray, gidx: np.ndarray, trim: float = 0.2,
                max_steps: int = 30, max_nfev: int = 100) -> tuple[LsqRun, np.ndarray, int]:
    """Minimise :func:`trimmed_rms` over ``theta[gidx]`` by concentration steps.

    Returns the last fit, the (P,) mask of the corners kept at the solution, and the number of
    concentration steps. The fit's costs are replaced by the trimmed RMS (px) at the start and
    at the end."""
    if layout.corrections:
        raise ValueError("the trimmed cost takes robot poses as exact (no corrections)")
    P = layout.n_points
    keep_n = max(1, int(round((1.0 - trim) * P)))
    theta = theta0.copy()
    start = trimmed_rms(corner_errors_px(layout, theta), trim)
    mask = None
    total = None
    n_steps = 0

    def best_share(th):
        new = np.zeros(P, bool)
        new[np.argsort(corner_errors_px(layout, th), kind="stable")[:keep_n]] = True
        return new

    for _ in range(max_steps):
        new = best_share(theta)
        if mask is not None and np.array_equal(new, mask):
            break
        mask, n_steps = new, n_steps + 1
        rows = np.concatenate([np.flatnonzero(np.repeat(mask, 2)), 2 * P + np.arange(
            layout.prior_index.size)])
        f = fit(layout, theta, gidx, None, max_nfev=max_nfev, rows=rows)
        theta = f.theta
        total = f if total is None else LsqRun(f.theta, f.converged, f.message,
                                            total.nfev + f.nfev, total.iterations + f.iterations,
                                            0, 0, f.jacobian, f.weights)
    end = trimmed_rms(corner_errors_px(layout, theta), trim)
    out = LsqRun(theta, total.converged, total.message, total.nfev, total.iterations, start, end,
              total.jacobian, total.weights)
    return out, best_share(theta), n_steps


def residuals_and_jacobian(layout: Layout, theta: np.ndarray, gidx: np.ndarray,
                           loss: str | None = None, loss_scale: float = 3.0
                           ) -> tuple[np.ndarray, np.ndarray]:
    """The (IRLS-weighted) residuals and Jacobian of the free parameters ``theta[gidx]`` at
    ``theta``, corrections eliminated when the layout has them: what one Gauss-Newton step from
    ``theta`` uses. Rows: corners (frame order), pose prior rows (6 per frame), global priors."""
    if layout.corrections:
        model = _Reduced(layout, theta, gidx, loss, loss_scale)
    else:
        model = _Direct(layout, theta, gidx)
    g = theta[gidx]
    r, J = model.fun(g), model.jac(g)
    n_c = 2 * layout.n_points
    w = robust_weights(r[:n_c], loss, loss_scale)
    sw = np.concatenate([np.sqrt(w), np.ones(r.size - n_c)])
    return r * sw, J * sw[:, None]
