"""Levenberg-Marquardt for the small, dense, tall problems of :mod:`armcal.solver.lsq`.

Minimises ``0.5 * sum(rho(f(x)_i ** 2))`` (``0.5 * |f(x)|^2`` without a loss) over ``x`` (n,),
with the conventions of ``scipy.optimize.least_squares``: ``fun(x)`` gives the (m,) residuals,
``jac(x)`` their (m, n) Jacobian, and a robust ``loss(z)`` gives the (3, m) array ``rho(z),
rho'(z), rho''(z)`` of ``z = f ** 2``; the residuals and Jacobian are rescaled for it as scipy
does (``J`` rows by ``sqrt(rho' + 2 rho'' f^2)``), so the Gauss-Newton model and the optimum
are the same as scipy's. The step solves ``(J^T J + mu D) h = -J^T f`` with ``D`` the largest
squared column norms of the (unscaled) Jacobian seen so far (Marquardt's scaling, MINPACK's
rule); ``mu`` is divided by 10
after a step whose gain ratio (actual over predicted decrease) is above 0.75, doubled below 0.25
and multiplied by 10 after a step that did not lower the cost (or gave non-finite residuals).
A step only counts for termination while ``mu <= 1`` (the step is then at least about half the
Gauss-Newton one): a step shrunk by heavy damping lowers the cost by little without being near
a minimum.

Termination as scipy's: ``ftol`` (the cost fell by less than ``ftol`` of itself on a step whose
gain ratio is above 0.25), ``xtol`` (the step, in variables scaled by the Jacobian's column
norms, is below ``xtol * (xtol + |x|)``), ``gtol`` (the gradient's largest entry); status 1
(gtol), 2 (ftol), 3 (xtol), 4 (both ftol and xtol), 0 (``max_nfev`` evaluations used, or the
damping reached ``MU_MAX`` without a step that lowers the cost).

Why not scipy's least_squares here: its trust-region method factors the whole (m, n) Jacobian
by SVD at every iteration (1 ms at 2850 x 22) and adds its own Python per iteration, 33 ms of a
0.28 s 25-frame solve (bench/bench_speed.py); with m >> n the (n, n) normal matrix carries
everything the step needs. tests/solver/test_lm.py compares the two on the same problems.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

EPS = float(np.finfo(float).eps)
#: Initial damping relative to the scaling D: the first step is (almost) Gauss-Newton, right
#: for the warm starts the solver makes.
MU0 = 1e-6
MU_MIN, MU_MAX = 1e-12, 1e16
#: Steps count for termination only at damping up to this.
MU_TERMINATE = 1.0

MESSAGES = {
    0: "The maximum number of function evaluations is exceeded.",
    1: "`gtol` termination condition is satisfied.",
    2: "`ftol` termination condition is satisfied.",
    3: "`xtol` termination condition is satisfied.",
    4: "Both `ftol` and `xtol` termination conditions are satisfied.",
}


@dataclass(frozen=True)
class LMResult:
    """``x`` (n,) the solution; ``status`` (above) and its ``message``; ``nfev``/``njev``
    residual and Jacobian evaluations; ``cost`` ``0.5 * sum(rho(f^2))`` at ``x``."""

    x: np.ndarray
    status: int
    message: str
    nfev: int
    njev: int
    cost: float


def _cost(f: np.ndarray, loss: Callable | None) -> float:
    """``0.5 * sum(rho(f^2))``; inf for residuals too large to square (a wild trial step)."""
    with np.errstate(over="ignore", invalid="ignore"):
        c = 0.5 * float(f @ f) if loss is None else 0.5 * float(np.sum(loss(f * f)[0]))
    return c if np.isfinite(c) else np.inf


def _model(f: np.ndarray, J: np.ndarray, loss: Callable | None):
    """(J^T J, J^T f) of the (robustly rescaled) residuals: the normal matrix and gradient;
    and the squared column norms of the Jacobian before the rescaling (the damping's scale:
    with every residual in a loss's linear part the rescaled curvature vanishes)."""
    col2 = np.einsum("ij,ij->j", J, J)
    if loss is not None:
        z = f * f
        rho = loss(z)
        scale = rho[1] + 2.0 * rho[2] * z
        scale[scale < EPS] = EPS
        scale = np.sqrt(scale)
        f = f * (rho[1] / scale)
        J = J * scale[:, None]
    return J.T @ J, J.T @ f, col2


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    try:
        L = np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, b, rcond=None)[0]
    return np.linalg.solve(L.T, np.linalg.solve(L, b))


def levenberg_marquardt(fun: Callable, jac: Callable, x0: np.ndarray,
                        loss: Callable | None = None, ftol: float = 1e-10,
                        xtol: float = 1e-10, gtol: float = 1e-8,
                        max_nfev: int = 100) -> LMResult:
    """Minimise from ``x0`` (see the module docstring); never raises on a hard problem: it
    stops with status 0 when ``max_nfev`` residual evaluations did not converge."""
    x = np.array(x0, dtype=float)
    f = fun(x)
    cost = _cost(f, loss)
    nfev, njev = 1, 1
    A, g, col2 = _model(f, jac(x), loss)
    D = np.maximum(col2, EPS)
    mu = MU0
    status = 0
    while True:
        if np.max(np.abs(g)) < gtol:
            status = 1
            break
        if nfev >= max_nfev or mu >= MU_MAX:
            break
        h = _solve(A + mu * np.diag(D), -g)
        x_new = x + h
        f_new = fun(x_new)
        nfev += 1
        cost_new = _cost(f_new, loss) if np.all(np.isfinite(f_new)) else np.inf
        predicted = -(g @ h + 0.5 * h @ A @ h)
        reduction = cost - cost_new
        ratio = reduction / predicted if predicted > 0 else 0.0
        col = np.sqrt(D)
        small_step = np.linalg.norm(h * col) < xtol * (xtol + np.linalg.norm(x * col))
        final = mu <= MU_TERMINATE
        if reduction > 0:
            x, f, cost = x_new, f_new, cost_new
            A, g, col2 = _model(f, jac(x), loss)
            njev += 1
            D = np.maximum(D, col2)
            f_ok = reduction < ftol * cost and ratio > 0.25
            if final and (f_ok or small_step):
                status = 4 if f_ok and small_step else 2 if f_ok else 3
                break
            if ratio > 0.75:
                mu = max(mu / 10.0, MU_MIN)
            elif ratio < 0.25:
                mu *= 2.0
        else:
            if final and small_step:      # no decrease from a step below the resolution of x
                status = 3
                break
            mu *= 10.0
    return LMResult(x, status, MESSAGES[status], nfev, njev, cost)
