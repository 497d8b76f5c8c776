"""The solver's Levenberg-Marquardt against scipy's least_squares, on the same problems."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

import armcal.solver.lsq as lsq
from armcal.solver.lm import levenberg_marquardt
from armcal.solver.problem import SolveOptions
from armcal.solver.refine import solve


def _decay(seed: int = 0):
    """y = a exp(-b t) + c with Gaussian noise and 4 gross outliers: (fun, jac, truth)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4, 60)
    truth = np.array([2.5, 1.3, 0.5])
    y = truth[0] * np.exp(-truth[1] * t) + truth[2] + rng.normal(0, 0.02, t.size)
    y[[5, 17, 33, 48]] += [1.5, -2.0, 1.2, 3.0]

    def fun(x):
        with np.errstate(over="ignore", invalid="ignore"):   # a wild trial step: inf, refused
            return (x[0] * np.exp(-x[1] * t) + x[2] - y) / 0.02

    def jac(x):
        with np.errstate(over="ignore"):
            e = np.exp(-x[1] * t)
        return np.stack([e, -x[0] * t * e, np.ones_like(t)], axis=1) / 0.02

    return fun, jac, truth


def test_robust_fit_is_scipys_optimum():
    """Huber loss (the solver's own callable) from a poor start: the same optimum as scipy's
    trust-region method to 1e-9, near the truth despite the outliers (which a plain fit is not)."""
    fun, jac, truth = _decay()
    loss = lsq._scipy_loss(60, "huber", 3.0)
    x0 = np.array([1.0, 0.5, 0.0])
    ours = levenberg_marquardt(fun, jac, x0, loss)
    ref = least_squares(fun, x0, jac=jac, method="trf", tr_solver="exact", x_scale="jac",
                        loss=loss, ftol=1e-10, xtol=1e-10, gtol=1e-8)
    assert ours.status > 0 and ref.status > 0
    np.testing.assert_allclose(ours.x, ref.x, rtol=1e-9, atol=1e-12)
    assert ours.cost == pytest.approx(ref.cost, rel=1e-12)
    plain = levenberg_marquardt(fun, jac, x0)
    assert np.abs(ours.x - truth).max() < 0.03 < np.abs(plain.x - truth).max()


def test_rosenbrock_from_the_classic_start():
    """f = (10 (x2 - x1^2), 1 - x1) from (-1.2, 1): a curved valley that defeats plain
    Gauss-Newton steps; the damping must find (1, 1)."""
    def fun(x):
        return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])

    def jac(x):
        return np.array([[-20 * x[0], 10.0], [-1.0, 0.0]])

    out = levenberg_marquardt(fun, jac, np.array([-1.2, 1.0]))
    assert out.status > 0 and out.message
    np.testing.assert_allclose(out.x, [1.0, 1.0], atol=1e-8)


def test_a_trial_point_with_non_finite_residuals_is_rejected():
    """Residuals that are NaN beyond x = 3: the step there is refused, damping grows and the
    minimum at x = 2.9 is still reached."""
    def fun(x):
        return np.array([x[0] - 2.9]) if x[0] < 3 else np.array([np.nan])

    def jac(x):
        return np.array([[1.0]])

    out = levenberg_marquardt(fun, jac, np.array([-40.0]))
    assert out.status > 0 and out.x[0] == pytest.approx(2.9, abs=1e-9)


def test_max_nfev_stops_with_status_0():
    fun, jac, _ = _decay()
    out = levenberg_marquardt(fun, jac, np.array([1.0, 0.5, 0.0]), max_nfev=2)
    assert out.status == 0 and out.nfev == 2 and "maximum number" in out.message


@pytest.mark.parametrize("setup", ["eye-to-hand", "eye-in-hand"])
def test_calibration_solve_is_the_one_scipy_reaches(synthetic_scene, setup, monkeypatch):
    """The whole robust solve (corrections, the arm's level estimated, rejection, intrinsics
    freed) with every fit done by scipy's least_squares (forced through the fallback) gives the
    same transforms and square size to 1e-9 (m, rad, relative): the optimum is the cost's, not
    the optimizer's."""
    problem, _ = synthetic_scene(41, setup=setup, n_poses=18, kinematic_error_mm=1.5,
                                 focal_error=0.01, n_outlier_frames=1)
    options = SolveOptions(estimate_robot_sigma=True, refine_intrinsics=True)
    ours = solve(problem, options)
    calls = []

    def give_up(fun, jac, x0, loss=None, **kw):
        calls.append(1)
        from armcal.solver.lm import LMResult
        return LMResult(np.array(x0, float), 0, "forced", 1, 1, 0.0)

    monkeypatch.setattr(lsq, "levenberg_marquardt", give_up)
    ref = solve(problem, options)
    assert calls, "the fallback was not exercised"
    for a, b in ((ours.hand_eye.T_mount_camera, ref.hand_eye.T_mount_camera),
                 (ours.hand_eye.T_mount_board, ref.hand_eye.T_mount_board)):
        assert np.abs(a - b).max() < 1e-9
    assert ours.hand_eye.square_size == pytest.approx(ref.hand_eye.square_size, rel=1e-9)
    assert [r.frame for r in ours.frames.rejected] == [r.frame for r in ref.frames.rejected]
    assert ours.convergence.converged and ref.convergence.converged
