"""Refinement: accuracy vs the Cramer-Rao bound, square size, outliers, trimmed cost, flags.

Tolerances are multiples of the scene's Cramer-Rao bound (CRB): for an efficient estimator the
squared error over the bound's trace is a weighted chi-square of 3 degrees of freedom divided
by 3, so |error| > 4 x RMS-CRB has probability < 1e-4 even when one axis dominates (chi2_1 > 16).
"""

from __future__ import annotations

import numpy as np
import pytest

from armcal.core.transforms import T_from_params, invert_T, params_of, rotation_angle_between
from armcal.solver.analysis import analyse
from armcal.solver.camera_model import Intrinsics, project_board
from armcal.solver.cramer_rao import cramer_rao_bound
from armcal.solver.initial_guess import METHODS, initial_guess
from armcal.solver.problem import CalibrationProblem, SolveOptions
from armcal.solver.refine import solve
from armcal.solver.residuals import evaluate, make_layout, sparse_jacobian, start_vector
from armcal.solver.robot_sigma import RobotSigma
from armcal.solver.state_index import StateIndex

SETUPS = ["eye-to-hand", "eye-in-hand"]


def _errors(result, truth):
    """(camera position error mm, camera rotation error deg)."""
    X, X_true = result.hand_eye.T_mount_camera, truth.hand_eye.T_mount_camera
    return (np.linalg.norm(X[:3, 3] - X_true[:3, 3]) * 1e3,
            np.rad2deg(rotation_angle_between(X, X_true)))


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("seed", [31, 32])
def test_robust_solve_is_within_a_few_crb(solved_scene, setup, seed):
    problem, truth, res = solved_scene(seed, setup=setup, n_poses=20, nominal_factor=1.025)
    crb = cramer_rao_bound(problem, truth)
    e_t, e_r = _errors(res, truth)
    assert res.convergence.converged
    assert e_t < 4 * crb.camera.position_rms_mm
    assert e_r < 4 * crb.camera.rotation_rms_deg
    assert abs(res.hand_eye.square_size - truth.hand_eye.square_size) < 4 * crb.square_size_std_m
    assert res.frames.rejected == () and res.frames.rejected_points == ()
    names = ("T_base_camera", "T_tcp_board") if setup == "eye-to-hand" else (
        "T_tcp_camera", "T_base_board")
    assert list(res.hand_eye.transforms) == list(names)
    assert res.hand_eye.transforms[names[0]] is res.hand_eye.T_mount_camera
    assert res.hand_eye.transforms[names[1]] is res.hand_eye.T_mount_board


def test_wrong_nominal_square_is_solved_while_closed_form_is_biased(solved_scene):
    problem, truth, res = solved_scene(33, n_poses=25, nominal_factor=1.025)
    guess = initial_guess(problem)
    X_true = truth.hand_eye.T_mount_camera
    closed = np.linalg.norm(guess.T_mount_camera[:3, 3] - X_true[:3, 3]) * 1e3
    e_t, _ = _errors(res, truth)
    crb = cramer_rao_bound(problem, truth)
    assert closed > 10.0                              # docs/method.md: ~20 mm on a typical cell
    assert e_t < 0.5                                  # "a fraction of a millimetre"
    ratio = res.hand_eye.square_size / truth.hand_eye.square_size
    assert abs(ratio - 1) < 4 * crb.square_size_std_m / 0.025
    assert not res.square_size_fixed


@pytest.mark.parametrize("setup", SETUPS)
def test_outlier_frames_are_rejected_and_named(solved_scene, setup):
    problem, truth, res = solved_scene(34, setup=setup, n_poses=25, n_outlier_frames=3,
                                       nominal_factor=1.025)
    assert {r.frame for r in res.frames.rejected} == set(truth.outlier_frame_ids)
    for r in res.frames.rejected:
        assert "mm" in r.reason and "\n" not in r.reason
        # the reason quantifies the bad pose: the offset was 20 mm
        mm = float(r.reason.split("reported tool pose is ")[1].split(" mm")[0])
        assert 17 < mm < 23
    inliers = [k for k, f in enumerate(problem.frame_ids) if f not in truth.outlier_frame_ids]
    crb = cramer_rao_bound(problem, truth, frames=inliers)
    e_t, e_r = _errors(res, truth)
    assert e_t < 4 * crb.camera.position_rms_mm and e_r < 4 * crb.camera.rotation_rms_deg
    assert set(res.used_frames) == {problem.frame_ids[k] for k in inliers}


def test_plain_least_squares_is_fooled_by_outliers(solved_scene):
    problem, truth, _ = solved_scene(34, n_poses=25, n_outlier_frames=3, nominal_factor=1.025)
    plain = solve(problem, SolveOptions(cost="plain"))
    assert plain.frames.rejected == ()
    assert _errors(plain, truth)[0] > 1.0


def _independent_trimmed_rms(problem, he, trim=0.2):
    """The method's trimmed cost from a HandEye's transforms, through camera_model only."""
    d = []
    pts = problem.board.corner_points(he.square_size)
    X, Y = he.T_mount_camera, he.T_mount_board
    for o in problem.observations:
        if problem.setup == "eye-to-hand":
            T = invert_T(X) @ o.T_base_tcp @ Y
        else:
            T = invert_T(X) @ invert_T(o.T_base_tcp) @ Y
        px = project_board(T, pts[o.corner_ids], he.intrinsics)
        d.append(np.linalg.norm(px - o.corners_px, axis=1))
    d = np.sort(np.concatenate(d))
    return float(np.sqrt(np.mean(d[:int(round((1 - trim) * d.size))] ** 2)))


def test_trimmed_cost_is_the_methods_cost_at_a_local_minimum(synthetic_scene):
    problem, truth = synthetic_scene(35, n_poses=15, nominal_factor=1.025, n_outlier_frames=1)
    res = solve(problem, SolveOptions(cost="trimmed"))
    assert res.cost == "trimmed" and res.convergence.converged
    value = _independent_trimmed_rms(problem, res.hand_eye)
    assert res.convergence.final_cost == pytest.approx(value, rel=1e-9)
    assert res.convergence.final_cost < res.convergence.initial_cost
    n_all = sum(o.corner_ids.size for o in problem.observations)
    assert len(res.frames.rejected_points) == n_all - round(0.8 * n_all)
    # local minimum: no single-parameter step of 1e-5 (m, rad, or 1e-5 relative size) lowers it
    base = value
    for which in ("T_mount_camera", "T_mount_board"):
        for k in range(6):
            for sgn in (-1, 1):
                p = params_of(getattr(res.hand_eye, which)).copy()
                p[k] += sgn * 1e-5
                moved = res.hand_eye.with_(**{which: T_from_params(p)})
                assert _independent_trimmed_rms(problem, moved) > base - 1e-9
    e_t, _ = _errors(res, truth)
    assert e_t < 1.0      # the outlier frame's corners fall in the trimmed 20 %


def test_fixed_square_size_is_kept_and_reported(synthetic_scene):
    problem, _ = synthetic_scene(36, n_poses=12)
    res = solve(problem, SolveOptions(fix_square_size=True))
    assert res.hand_eye.square_size == problem.board.square_size and res.square_size_fixed
    assert np.all(res.covariance[StateIndex.scale] == 0)
    assert "square size fixed" in res.covariance_note


def test_intrinsics_refinement_is_explicit(synthetic_scene):
    problem, truth = synthetic_scene(37, n_poses=25)
    K = truth.hand_eye.intrinsics.K.copy()
    K[0, 0] *= 1.01
    K[0, 2] += 4.0
    wrong = Intrinsics(1280, 720, K, truth.hand_eye.intrinsics.dist)
    p = CalibrationProblem(problem.setup, problem.board, wrong, problem.observations)
    fixed = solve(p)
    refined = solve(p, SolveOptions(refine_intrinsics=True))
    assert not fixed.intrinsics_refined and np.array_equal(fixed.hand_eye.intrinsics.K, wrong.K)
    assert refined.intrinsics_refined and "fx" in refined.parameter_names
    sd = np.sqrt(np.diag(refined.covariance))
    i_fx, i_cx = refined.parameter_names.index("fx"), refined.parameter_names.index("cx")
    # refined values within 5 of their own standard deviations of the truth
    K, K_true = refined.hand_eye.intrinsics.K, truth.hand_eye.intrinsics.K
    assert abs(K[0, 0] - K_true[0, 0]) < 5 * sd[i_fx]
    assert abs(K[0, 2] - K_true[0, 2]) < 5 * sd[i_cx]
    assert refined.residuals.rms_px < fixed.residuals.rms_px
    assert _errors(refined, truth)[0] < _errors(fixed, truth)[0]


def test_joint_refinement_holds_k3_unless_asked(synthetic_scene):
    problem, truth = synthetic_scene(37, n_poses=15)
    dist = truth.hand_eye.intrinsics.dist.copy()
    dist[4] = 0.0  # k3 as the intrinsics estimate leaves it
    start = Intrinsics(1280, 720, truth.hand_eye.intrinsics.K, dist)
    p = CalibrationProblem(problem.setup, problem.board, start, problem.observations)
    held = solve(p, SolveOptions(refine_intrinsics=True))
    freed = solve(p, SolveOptions(refine_intrinsics=True, refine_k3=True))
    assert held.hand_eye.intrinsics.dist[4] == 0.0 and held.hand_eye.intrinsics.dist[0] != dist[0]
    assert freed.hand_eye.intrinsics.dist[4] != 0.0
    i_k3 = held.parameter_names.index("k3")
    assert held.covariance[i_k3, i_k3] == 0.0  # a held parameter has no variance


def test_same_input_gives_identical_result(synthetic_scene):
    problem, _ = synthetic_scene(38, n_poses=12, n_outlier_frames=1)
    a, b = solve(problem), solve(problem)
    assert np.array_equal(a.hand_eye.T_mount_camera, b.hand_eye.T_mount_camera)
    assert np.array_equal(a.hand_eye.T_mount_board, b.hand_eye.T_mount_board)
    assert a.hand_eye.square_size == b.hand_eye.square_size
    assert np.array_equal(a.covariance, b.covariance)
    assert a.frames.rejected == b.frames.rejected


#: The synthetic scenes' true robot noise, taken as known (the CRB assumes known noise levels).
KNOWN_NOISE = SolveOptions(robot_sigma_translation_m=5e-5,
                           robot_sigma_rotation_rad=float(np.deg2rad(0.01)),
                           estimate_robot_sigma=False)


def test_result_fields_and_jacobian_covariance_match_the_crb(solved_scene):
    problem, truth, res = solved_scene(39, options=KNOWN_NOISE, n_poses=20)
    assert set(res.residuals.per_frame_rms_px) == set(res.used_frames) == set(problem.frame_ids)
    assert res.corrections_theta.shape == (len(res.used_frames), 6)
    assert all(c.translation_mm.shape == (3,) for c in res.pose_corrections().values())
    assert res.robot_sigma.translation_m == KNOWN_NOISE.robot_sigma_translation_m
    assert not res.robot_sigma_estimated
    C = res.covariance[StateIndex.transforms_and_scale, StateIndex.transforms_and_scale]
    assert np.allclose(C, C.T) and np.all(np.linalg.eigvalsh(C) > 0)
    crb = cramer_rao_bound(problem, truth)
    # same model and noise levels, evaluated at the estimate instead of the truth and with the
    # estimated corner sigma: the translation variances agree within 30 %
    sd_t = np.sqrt(np.diag(C)[StateIndex.camera_translation]) * 1e3
    assert np.allclose(sd_t, crb.camera.position_std_mm, rtol=0.3)
    assert res.corner_sigma_weight_px == pytest.approx(truth.config.corner_sigma_px, rel=0.15)
    assert analyse(problem, res).observability.condition_number > 1
    assert analyse(problem, res).observability.weak_parameters == ()
    assert res.options == KNOWN_NOISE and res.convergence.initial_method in METHODS


@pytest.mark.parametrize("setup", SETUPS)
def test_the_arms_error_level_is_estimated_from_the_data(solved_scene, synthetic_scene, setup):
    """Started from the 'ur' preset (1 mm / 0.05 deg, 20 times the scene's noise), the estimate
    finds the scene's true noise (0.05 mm / 0.01 deg per axis): over 8 scenes of 20 frames its
    spread was 0.037-0.080 mm (sd about 25 %), so a factor of 2 either way is about 3 sd. With
    kinematic errors (1.5 mm RMS at the tool, 0.87 mm per axis) it finds the part of that level
    that varies between poses (measured 0.4-0.6 of it; the rest is common to every frame and is
    the error bars' floor), far above the repeatability."""
    problem, truth, res = solved_scene(39, setup=setup, n_poses=20)
    assert res.robot_sigma_estimated
    assert res.robot_sigma_preset == RobotSigma(1e-3, np.radians(0.05))
    assert 5e-5 / 2 < res.robot_sigma.translation_m < 5e-5 * 2
    assert np.deg2rad(0.01) / 2 < res.robot_sigma.rotation_rad < np.deg2rad(0.01) * 2
    kin_problem, kin_truth = synthetic_scene(39, setup=setup, n_poses=20,
                                             kinematic_error_mm=1.5)
    kin = solve(kin_problem)
    per_axis = kin_truth.kinematic_rms_mm / np.sqrt(3) / 1000
    assert 0.25 * per_axis < kin.robot_sigma.translation_m < 1.5 * per_axis
    assert kin.robot_sigma.translation_m > 5 * 5e-5


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("intr", [False, True])
def test_analytic_jacobian_matches_finite_differences(synthetic_scene, setup, intr):
    problem, truth = synthetic_scene(40, setup=setup, n_poses=4)
    L = make_layout(problem, corrections=True, refine_intrinsics=intr, sigma_px=0.15)
    he = truth.hand_eye
    theta = start_vector(L, he.T_mount_camera, he.T_mount_board, he.square_size, truth.delta)
    theta = theta + np.random.default_rng(0).normal(size=theta.size) * 1e-3
    J = sparse_jacobian(L, theta).toarray()
    for k in range(theta.size):
        h = 1e-6 * max(1.0, abs(theta[k]))
        e = np.zeros(theta.size)
        e[k] = h
        num = (evaluate(L, theta + e) - evaluate(L, theta - e)) / (2 * h)
        # central differences: truncation ~h^2, rounding ~1e-16/h -> 1e-6 relative
        assert np.allclose(J[:, k], num, atol=1e-5 * max(1.0, np.abs(num).max())), k


def test_robot_sigma_can_be_estimated_from_the_data(synthetic_scene):
    """Robot noise 4x / 3x the defaults: variance components recover it. 30 frames give ~70
    redundant translation components (estimate sd ~9 %: 25 % is ~3 sd) and fewer for rotation."""
    problem, truth = synthetic_scene(71, n_poses=30, robot_sigma_translation_m=2e-4,
                                     robot_sigma_rotation_rad=float(np.deg2rad(0.03)))
    res = solve(problem, SolveOptions(estimate_robot_sigma=True))
    assert res.robot_sigma.translation_m == pytest.approx(2e-4, rel=0.25)
    assert res.robot_sigma.rotation_rad == pytest.approx(np.deg2rad(0.03), rel=0.35)
    assert res.options.estimate_robot_sigma


def test_inner_block_solve_survives_a_singular_block():
    """A block singular in floating point (a trial point far off the solution) gets a finite,
    damped answer; well-conditioned blocks are solved exactly."""
    from armcal.solver.lsq import solve_blocks

    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 6, 6))
    H = A @ A.transpose(0, 2, 1) + 6 * np.eye(6)
    u = rng.normal(size=(6, 1))
    H[1] = 1e16 * (u @ u.T)                      # rank one: singular
    b = rng.normal(size=(3, 6, 2))
    x = solve_blocks(H, b)
    assert np.all(np.isfinite(x))
    for k in (0, 2):
        np.testing.assert_allclose(H[k] @ x[k], b[k], atol=1e-10)
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.solve(H[1:2], b[1:2])


@pytest.mark.parametrize("setup", SETUPS)
def test_frame_batched_products_equal_the_per_corner_ones(synthetic_scene, setup, monkeypatch):
    """Per-frame products run as batched (F, n, ...) blocks, padded with zero rows when frames
    have different corner counts: the same residuals and Jacobian blocks as the plain
    per-corner products, for equal and unequal frames."""
    import armcal.solver.residuals as residuals_module

    problem, truth = synthetic_scene(41, setup=setup, n_poses=6)
    masks = [np.arange(o.corner_ids.size) % (k + 2) != 1 if k in (1, 4) else
             np.ones(o.corner_ids.size, bool) for k, o in enumerate(problem.observations)]
    he = truth.hand_eye
    rng = np.random.default_rng(1)
    for point_mask in (None, masks):
        L = make_layout(problem, point_mask=point_mask, corrections=True,
                        refine_intrinsics=True, sigma_px=0.15)
        assert (L.points_per_frame > 0) == (point_mask is None)
        theta = start_vector(L, he.T_mount_camera, he.T_mount_board, he.square_size, truth.delta)
        theta = theta + rng.normal(size=theta.size) * 1e-2
        batched = [evaluate(L, theta, jacobian=j) for j in (False, "delta", True)]
        with monkeypatch.context() as m:
            m.setattr(residuals_module, "_by_frame",
                      lambda layout, A, M: A @ M[layout.frame_index])
            plain = [evaluate(L, theta, jacobian=j) for j in (False, "delta", True)]
        for a, b in zip([batched[0], *batched[1], *batched[2]],
                        [plain[0], *plain[1], *plain[2]], strict=True):
            if b is not None:
                assert np.allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())


def test_frame_gram_pads_unequal_frames_exactly():
    """Per-frame sums of outer products, frames of 0 to 7 rows, against a loop."""
    from armcal.solver.segments import frame_gram

    rng = np.random.default_rng(3)
    rows_frame = np.repeat(np.arange(6), [3, 0, 7, 1, 7, 2])
    A, B = rng.normal(size=(rows_frame.size, 4)), rng.normal(size=(rows_frame.size, 2))
    got = frame_gram(A, B, rows_frame, 6)
    for f in range(6):
        sel = rows_frame == f
        assert np.allclose(got[f], A[sel].T @ B[sel], atol=1e-13)


def test_loose_stage_tolerance_reaches_the_converged_solution(synthetic_scene, monkeypatch):
    """The fits before the last stage stop at STAGE_TOL (they only pick the arm's level and the
    outliers); the answer is the one of a solve that converges every fit to FINAL_TOL: the same
    rejections and arm level, the transforms within 1e-9 m and rad (measured: 2e-12), with
    fewer evaluations (33 against 43)."""
    import armcal.solver.refine as refine

    problem, _ = synthetic_scene(31, n_poses=20, kinematic_error_mm=1.5, focal_error=0.01,
                                 n_outlier_frames=1)
    options = SolveOptions(estimate_robot_sigma=True)
    loose = solve(problem, options)
    monkeypatch.setattr(refine, "STAGE_TOL", refine.FINAL_TOL)
    tight = solve(problem, options)
    assert refine.STAGE_TOL == refine.FINAL_TOL and loose.convergence.nfev < tight.convergence.nfev
    assert [r.frame for r in loose.frames.rejected] == [r.frame for r in
                                                            tight.frames.rejected]
    assert loose.frames.rejected and loose.used_frames == tight.used_frames
    X_a, X_b = loose.hand_eye.T_mount_camera, tight.hand_eye.T_mount_camera
    assert np.abs(X_a[:3, 3] - X_b[:3, 3]).max() < 1e-9
    assert rotation_angle_between(X_a, X_b) < 1e-9
    assert loose.robot_sigma.translation_m == pytest.approx(tight.robot_sigma.translation_m,
                                                            rel=1e-6)
