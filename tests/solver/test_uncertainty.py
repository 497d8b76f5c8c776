"""Bootstrap and Jacobian uncertainty: deterministic, labelled, and calibrated against the truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from armcal.solver.cramer_rao import cramer_rao_bound
from armcal.solver.problem import SolveOptions
from armcal.solver.refine import solve
from armcal.solver.robot_sigma import RobotSigma
from armcal.solver.synthetic import SceneConfig, make_scene
from armcal.solver.uncertainty import bootstrap, jacobian_uncertainty, monte_carlo_matrix_std


def test_same_seed_identical_and_independent_of_worker_count(solved_scene):
    problem, _, res = solved_scene(61, n_poses=12)
    seen_a, seen_b = [], []
    a = bootstrap(problem, res, n_resamples=8, seed=3, workers=1, n_monte_carlo=200,
                  progress=lambda done, total: seen_a.append((done, total)), method="re-solve")
    b = bootstrap(problem, res, n_resamples=8, seed=3, workers=2, n_monte_carlo=200,
                  progress=lambda done, total: seen_b.append((done, total)), method="re-solve")
    c = bootstrap(problem, res, n_resamples=8, seed=4, workers=1, n_monte_carlo=200,
                  method="re-solve")
    # progress: one report per resample in process, per finished chunk on workers, ending at 8
    assert seen_a == [(k, 8) for k in range(1, 9)]
    assert seen_b[-1] == (8, 8) and [d for d, _ in seen_b] == sorted(d for d, _ in seen_b)
    assert np.array_equal(a.covariance, b.covariance)
    for name in a.transforms:
        assert np.array_equal(a.transforms[name].matrix_std, b.transforms[name].matrix_std)
    assert not np.array_equal(a.covariance, c.covariance)


@pytest.mark.parametrize("n_poses", [8, 25])
def test_one_step_bootstrap_matches_re_solving_every_resample(solved_scene, n_poses,
                                                              monkeypatch):
    """The default bootstrap (one Gauss-Newton step per resample) against re-solving each
    resample, same resamples, the arm's floor left out so that only the sampling part is
    compared: the stds agree to 0.5 % at 8 frames (measured; the step's error is second order
    in the resample's shift); bound 2 %."""
    import armcal.solver.uncertainty as uncertainty

    monkeypatch.setattr(uncertainty, "_floor_of", lambda result: None)
    problem, _, res = solved_scene(62, n_poses=n_poses)
    step = bootstrap(problem, res, n_resamples=40, seed=5, workers=2, n_monte_carlo=200)
    full = bootstrap(problem, res, n_resamples=40, seed=5, workers=2, n_monte_carlo=200,
                     method="re-solve")
    assert "one Gauss-Newton step" in step.measures and "re-solved" in full.measures
    np.testing.assert_allclose(step.parameter_std, full.parameter_std, rtol=0.02)


def test_labels_frames_and_shapes(solved_scene):
    problem, _, res = solved_scene(61, n_poses=12)
    u = bootstrap(problem, res, n_resamples=8, seed=0, workers=1, n_monte_carlo=200)
    j = jacobian_uncertainty(res, n_monte_carlo=200)
    for x in (u, j):
        assert "sampling error" in x.measures and "common-mode floor" in x.measures
        assert set(x.transforms) == {"T_base_camera", "T_tcp_board"}
        assert x.transforms["T_base_camera"].axes == "base frame"
        assert x.transforms["T_tcp_board"].axes == "tcp frame"
        s = x.transforms["T_base_camera"]
        assert s.translation_std_mm.shape == (3,) and s.rotation_std_deg.shape == (3,)
        assert s.matrix_std.shape == (4, 4) and np.all(s.matrix_std[3] == 0)
        assert x.parameter_std.shape == (13,) and x.square_size_std_mm > 0
    assert u.method == "bootstrap" and u.n_resamples == 8 and u.n_failed == 0


def test_monte_carlo_matrix_std_is_taken_over_all_samples():
    """The original code took the std inside the loop; done right, the translation column's std
    is the translation sigma and a small rotation about z shows as sigma_rz in R[0, 1]."""
    cov = np.diag([1e-6, 4e-6, 9e-6, 0.0, 0.0, 1e-6])
    m = monte_carlo_matrix_std(np.zeros(6), cov, 20000, np.random.default_rng(0))
    # 20000 samples: std estimates within 0.5 % (1 sigma); allow 3 %
    assert m[:3, 3] == pytest.approx([1e-3, 2e-3, 3e-3], rel=0.03)
    assert m[0, 1] == pytest.approx(1e-3, rel=0.03) and m[1, 0] == pytest.approx(1e-3, rel=0.03)
    assert m[2, 2] < 1e-9 and np.all(m[3] == 0)


def test_jacobian_uncertainty_matches_the_crb(solved_scene):
    """With the robot noise known and equal to the arm's repeatability there is no common-mode
    floor, so the Jacobian's std is the sampling error the CRB bounds."""
    known = SolveOptions(robot_sigma_translation_m=5e-5,
                         robot_sigma_rotation_rad=float(np.deg2rad(0.01)),
                         estimate_robot_sigma=False)
    problem, truth, res = solved_scene(62, options=known, n_poses=20)
    j = jacobian_uncertainty(res, n_monte_carlo=200)
    crb = cramer_rao_bound(problem, truth)
    # same model at the estimate instead of the truth, estimated corner sigma: within 30 %
    s = j.transforms["T_base_camera"]
    assert np.allclose(s.translation_std_mm, crb.camera.position_std_mm, rtol=0.3)
    assert np.allclose(s.rotation_std_deg, crb.camera.rotation_std_deg, rtol=0.3)


def test_std_matches_the_actual_error_spread_over_scenes():
    """30 scenes (both setups, 12 frames), 10 resamples each: the RMS of the predicted per-axis
    std against the RMS of the actual per-axis errors. 90 error components give the RMS error a
    relative sd of about 1/sqrt(180) = 7.5 %; the bootstrap std averaged over 90 components of
    10 resamples adds ~3 %. A correct std lands in 0.7-1.4 with > 4 sd to spare; a std off by
    2x (the original's class of bug) cannot."""
    err, sb, sj = [], [], []
    for i in range(30):
        setup = "eye-to-hand" if i % 2 == 0 else "eye-in-hand"
        problem, truth = make_scene(500 + i, SceneConfig(setup=setup, n_poses=12,
                                                         nominal_factor=1.025))
        res = solve(problem)
        u = bootstrap(problem, res, n_resamples=10, seed=i, workers=1, n_monte_carlo=10)
        j = jacobian_uncertainty(res, n_monte_carlo=10)
        name = next(iter(u.transforms))
        d_rot = (Rotation.from_matrix(res.hand_eye.T_mount_camera[:3, :3])
                 * Rotation.from_matrix(truth.hand_eye.T_mount_camera[:3, :3]).inv()).as_rotvec()
        e_t = (res.hand_eye.T_mount_camera[:3, 3] - truth.hand_eye.T_mount_camera[:3, 3]) * 1e3
        err.append(np.r_[e_t, np.rad2deg(d_rot)])
        for lst, x in ((sb, u), (sj, j)):
            t = x.transforms[name]
            lst.append(np.r_[t.translation_std_mm, t.rotation_std_deg])
    err, sb, sj = np.array(err), np.array(sb), np.array(sj)
    for s in (sb, sj):
        for sl in (slice(0, 3), slice(3, 6)):
            ratio = np.sqrt(np.mean(s[:, sl] ** 2) / np.mean(err[:, sl] ** 2))
            assert 0.7 < ratio < 1.4, ratio


@pytest.mark.parametrize("centre, lever", [((0.6, 0.0, 0.0), 0.6), ((0.1, 0.05, 0.0), 0.3)])
def test_the_floors_angle_follows_its_position_part_over_the_work_areas_distance(
        solved_scene, centre, lever):
    """An arm 2 mm off per axis whose frames show almost no rotation error (the AprilGrid sim
    cell: 0.019 deg per frame, while the common-mode rotation over its poses was 0.2 deg and the
    camera 6.4 of its old 1-sigma off): joint offsets turn what they move, so the floor's angle
    is at least 2 mm over the distance from the base to the work area (at least 0.3 m), and
    the camera's rotation std carries it."""
    from dataclasses import replace

    from armcal.solver import arm_floor

    _, _, res = solved_scene(62, n_poses=12)
    arm = replace(res, robot_sigma=RobotSigma(2e-3, 1e-5),
                  tcp_centre_m=np.array(centre))
    floor_t, floor_r = arm_floor.floor_of(arm)
    assert floor_t == pytest.approx(2e-3)
    assert floor_r == pytest.approx(2e-3 / lever)
    std_deg = jacobian_uncertainty(arm).transforms[res.setup.camera_transform].rotation_std_deg
    assert np.all(std_deg >= np.degrees(2e-3 / lever))
