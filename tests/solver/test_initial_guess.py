"""PnP board poses and OpenCV's seven closed-form hand-eye methods, with the right conventions."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.core.errors import DegenerateDataError
from armcal.core.transforms import rotation_angle_between
from armcal.solver.initial_guess import METHODS, initial_guess
from armcal.solver.problem import CalibrationProblem

SETUPS = ["eye-to-hand", "eye-in-hand"]
EXACT = {"corner_sigma_px": 0.0, "robot_sigma_translation_m": 0.0,
         "robot_sigma_rotation_rad": 0.0}


@pytest.mark.parametrize("setup", SETUPS)
def test_every_method_recovers_exact_data(synthetic_scene, setup):
    """With exact data each method is exact: a wrong argument convention (e.g. not inverting the
    tool poses for eye-to-hand) would put it centimetres to metres off."""
    problem, truth = synthetic_scene(21, setup=setup, n_poses=12, **EXACT)
    guess = initial_guess(problem)
    assert set(guess.candidates) == set(METHODS) and len(METHODS) == 7
    for name, c in guess.candidates.items():
        assert c.error is None, name
        X_true, Y_true = truth.hand_eye.T_mount_camera, truth.hand_eye.T_mount_board
        assert np.linalg.norm(c.T_mount_camera[:3, 3] - X_true[:3, 3]) < 1e-6, name
        assert np.linalg.norm(c.T_mount_board[:3, 3] - Y_true[:3, 3]) < 1e-6, name
        assert rotation_angle_between(c.T_mount_camera, truth.hand_eye.T_mount_camera) < 1e-6, name
        assert c.rms_px < 1e-4, name
    expected = (("T_base_camera", "T_tcp_board") if setup == "eye-to-hand"
                else ("T_tcp_camera", "T_base_board"))
    assert problem.setup.transform_names == expected


@pytest.mark.parametrize("setup", SETUPS)
def test_best_candidate_is_the_lowest_reprojection_cost(synthetic_scene, setup):
    problem, _ = synthetic_scene(22, setup=setup, n_poses=15, nominal_factor=1.025)
    guess = initial_guess(problem)
    rms = {k: c.rms_px for k, c in guess.candidates.items()}
    assert guess.method == min(rms, key=rms.get)
    assert np.array_equal(guess.T_mount_camera, guess.candidates[guess.method].T_mount_camera)
    assert not np.allclose(guess.T_mount_camera, np.eye(4))        # never an identity start


def test_wrong_nominal_square_size_biases_closed_form(synthetic_scene):
    """docs/method.md: with a 2.5 % square-size error the closed-form methods put the camera
    ~10-20 mm off (every PnP translation scales with the board). Exact data isolate the bias.
    OpenCV's ANDREFF solves a scale factor and gets the camera right, but then the board offset
    (from the nominal-scale PnP poses) is off instead: no method gets both."""
    problem, truth = synthetic_scene(23, n_poses=15, nominal_factor=1.025, **EXACT)
    guess = initial_guess(problem)
    for name, c in guess.candidates.items():
        e_x = np.linalg.norm(c.T_mount_camera[:3, 3] - truth.hand_eye.T_mount_camera[:3, 3])
        e_y = np.linalg.norm(c.T_mount_board[:3, 3] - truth.hand_eye.T_mount_board[:3, 3])
        assert max(e_x, e_y) > 0.005, name
        if name != "ANDREFF":
            assert e_x > 0.005, name


def test_corner_sigma_is_estimated_from_pnp_residuals(synthetic_scene):
    problem, _ = synthetic_scene(24, n_poses=20, corner_sigma_px=0.25)
    guess = initial_guess(problem)
    # per-frame estimates have 102 degrees of freedom (14 % sd); the median of 20 is within ~5 %
    assert guess.corner_sigma_px == pytest.approx(0.25, rel=0.12)
    assert set(guess.T_camera_board) == set(problem.frame_ids)


def test_too_few_frames_with_a_pose(synthetic_scene):
    problem, _ = synthetic_scene(25, n_poses=6)
    obs = list(problem.observations)
    # four frames see too few corners for PnP
    for k in range(4):
        o = obs[k]
        obs[k] = type(o)(o.frame_id, o.T_base_tcp, o.corner_ids[:4], o.corners_px[:4])
    small = CalibrationProblem(problem.setup, problem.board, problem.intrinsics, tuple(obs))
    with pytest.raises(DegenerateDataError, match="only 2 frames"):
        initial_guess(small)


def test_chi2_median_matches_scipy_stats():
    from scipy.stats import chi2

    from armcal.solver.initial_guess import chi2_median

    for dof in (1, 2, 5, 7.5, 12, 100):
        assert chi2_median(dof) == pytest.approx(chi2.median(dof), rel=1e-12)


def _pose_distance(T_a: np.ndarray, T_b: np.ndarray) -> np.ndarray:
    """spread_subset's metric: metres apart plus degrees apart counted as 10 mm each."""
    cos = np.clip((np.einsum("nij,nij->n", T_a[:, :3, :3], T_b[:, :3, :3]) - 1) / 2, -1, 1)
    return np.linalg.norm(T_a[:, :3, 3] - T_b[:, :3, 3], axis=1) + np.degrees(np.arccos(cos)) * 0.01


def test_spread_subset_covers_the_poses(synthetic_scene):
    """Farthest-point sampling: every pose left out is no farther from the nearest chosen pose
    than the two closest chosen poses are from each other (a subset bunched in one corner of
    the workspace, or simply the first k frames, fails this)."""
    from armcal.solver.initial_guess import spread_subset

    problem, _ = synthetic_scene(26, n_poses=40)
    T = np.array([o.T_base_tcp for o in problem.observations])
    assert np.array_equal(spread_subset(T[:9], 12), np.arange(9))
    chosen = spread_subset(T, 12)
    assert chosen.size == 12 and np.array_equal(chosen, np.unique(chosen)) and chosen[0] == 0
    pair = [_pose_distance(T[chosen], np.repeat(T[i][None], 12, 0)) for i in chosen]
    closest_chosen = min(np.sort(d)[1] for d in pair)
    left_out = [i for i in range(40) if i not in set(chosen)]
    nearest = [_pose_distance(T[chosen], np.repeat(T[i][None], 12, 0)).min() for i in left_out]
    assert max(nearest) <= closest_chosen + 1e-12
    first = np.arange(12)
    nearest_first = [_pose_distance(T[first], np.repeat(T[i][None], 12, 0)).min()
                     for i in range(12, 40)]
    assert max(nearest_first) > max(nearest)


def test_closed_forms_on_a_subset_reach_the_same_solution(synthetic_scene):
    """The closed forms see 12 of 60 frames (their cost grows with the square of the frames);
    the start is close to the truth and the refined solution is the one the start from every
    frame reaches: the optimum does not depend on the start."""
    from armcal.solver.initial_guess import MAX_CLOSED_FORM_FRAMES
    from armcal.solver.refine import solve

    problem, truth = synthetic_scene(27, n_poses=60, kinematic_error_mm=1.5, focal_error=0.01)
    assert MAX_CLOSED_FORM_FRAMES < 60
    subset, every = initial_guess(problem), initial_guess(problem, max_closed_form_frames=None)
    X_true = truth.hand_eye.T_mount_camera
    for guess in (subset, every):
        # a start: the 1.5 mm arm and the 1 % focal error leave it some mm off, never 10s
        assert np.linalg.norm(guess.T_mount_camera[:3, 3] - X_true[:3, 3]) < 0.03
    a, b = solve(problem, guess=subset), solve(problem, guess=every)
    assert not np.allclose(subset.T_mount_camera, every.T_mount_camera, atol=1e-6)
    assert np.abs(a.hand_eye.T_mount_camera - b.hand_eye.T_mount_camera).max() < 1e-6
    assert a.hand_eye.square_size == pytest.approx(b.hand_eye.square_size, rel=1e-6)
