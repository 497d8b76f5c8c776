"""Hand-eye solves on tag targets (synthetic scenes, corners projected analytically): a single
tag's 4 corners solve from many diverse views with honest, wide error bars; several tags on two
planes; the PnP corner noise of 4-corner frames; checkerboard frames keep their 6-corner rule."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.core.frames import T_camera_board
from armcal.core.transforms import make_T
from armcal.solver.board import board_from_dict
from armcal.solver.camera_model import project_board
from armcal.solver.handeye import HandEye
from armcal.solver.information import NoiseModel, frame_information
from armcal.solver.initial_guess import initial_guess
from armcal.solver.problem import CalibrationProblem, Observation
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene
from armcal.solver.uncertainty import jacobian_uncertainty

TAG = board_from_dict({"type": "apriltag", "family": "tag36h11", "tag_size": 0.048,
                       "ids": [10]})
MULTI = board_from_dict({"type": "apriltag", "family": "tag25h9", "tag_size": 0.04,
                         "ids": [0, 1, 2, 3],
                         "tag_poses": [[-0.1, -0.04, 0, 0, 0, 0], [-0.1, 0.04, 0, 0, 0, 0],
                                       [0.1, -0.04, -0.02, 0, -0.35, 0],
                                       [0.1, 0.04, -0.02, 0, -0.35, 0]]})
SIGMA_PX = 0.02  # what the edge fit gives on the simulated cell (bench/bench_targets.py)


def _centre(board) -> np.ndarray:
    pts = board.corner_points()
    return 0.5 * (pts.min(axis=0) + pts.max(axis=0))


def tag_scene(seed: int, board, *, setup="eye-to-hand", n_poses=60, nominal_factor=1.0,
              sigma_px=SIGMA_PX, **kw):
    """A make_scene cell with ``board`` fixed where its checkerboard was (same centre, same
    plane): (tag problem, checkerboard problem, true hand-eye of the tag's board side)."""
    problem, truth = make_scene(seed, SceneConfig(setup=setup, n_poses=n_poses,
                                                  corner_sigma_px=sigma_px,
                                                  nominal_factor=nominal_factor, **kw))
    he = truth.hand_eye
    true_board = board.scaled(board.square_size / nominal_factor)
    checker = problem.board.scaled(he.square_size)
    Y = he.T_mount_board @ make_T(np.eye(3), _centre(checker) - _centre(true_board))
    rng = np.random.default_rng([seed, 1])
    obs = []
    for o, T_true in zip(problem.observations, truth.T_base_tcp, strict=True):
        T_cb = T_camera_board(setup, he.T_mount_camera, T_true, Y)
        px = project_board(T_cb, true_board.corner_points(), he.intrinsics)
        px = px + rng.normal(scale=sigma_px, size=px.shape)
        obs.append(Observation(o.frame_id, o.T_base_tcp, np.arange(board.n_corners), px))
    tag_problem = CalibrationProblem(setup, board, problem.intrinsics, tuple(obs))
    return tag_problem, problem, he


def _camera_error(result, he) -> tuple[float, float]:
    """(camera position error mm, its 1-sigma: norm of the per-axis Jacobian std)."""
    X = result.hand_eye.T_mount_camera
    err = float(np.linalg.norm(X[:3, 3] - he.T_mount_camera[:3, 3]) * 1e3)
    unc = jacobian_uncertainty(result).transforms[result.setup.camera_transform]
    return err, float(np.linalg.norm(unc.translation_std_mm))


@pytest.mark.parametrize("setup", ["eye-to-hand", "eye-in-hand"])
def test_a_single_tag_solves_from_many_diverse_views_with_wide_error_bars(setup):
    """60 views of one 48 mm tag (4 corners each), the poses of a checkerboard scene: solved,
    within 3 of its 1-sigma, and the error bars say how much weaker 4 corners are than the
    54 of a 9x6 checkerboard at the same poses (measured 1.3-3x wider at equal corner noise)."""
    tag_problem, checker_problem, he = tag_scene(3, TAG, setup=setup)
    res = solve(tag_problem)
    assert len(res.used_frames) >= 57
    err, sd = _camera_error(res, he)
    assert err < 3 * sd, (err, sd)
    checker = solve(checker_problem)
    _, sd_checker = _camera_error(checker, he)
    assert sd > 1.2 * sd_checker, (sd, sd_checker)
    # the corner noise the solver weights by is the tag corners' own
    assert res.corner_sigma_weight_px == pytest.approx(SIGMA_PX, rel=0.3)


def test_pnp_corner_noise_of_4_corner_frames_is_on_sigmas_scale():
    """The solver's corner sigma comes from per-frame PnP residuals (median of SSR / dof). A
    4-corner frame has 2 dof, and the median of chi2(2) / 2 is 0.69: uncorrected, a single tag's
    sigma would come out 17 % low. Over 300 frames the estimate's spread is ~5 %."""
    tag_problem, _, _ = tag_scene(5, TAG, n_poses=300)
    guess = initial_guess(tag_problem)
    assert guess.corner_sigma_px == pytest.approx(SIGMA_PX, rel=0.1)


@pytest.mark.parametrize("seed", [21, 22])
def test_few_single_tag_views_give_wide_but_honest_error_bars(seed):
    """10 views of a single tag with 0.1 px corners: no frame is refused for having 4 corners,
    and what the frames cannot pin shows in the error bars, not in a hidden error: the camera
    is within 3 of its 1-sigma, which is wider than the same poses give with a checkerboard
    (measured 1.5-3.5x over four cells; 6 views: up to 6x and 2 mm)."""
    setup = ("eye-to-hand", "eye-in-hand")[seed % 2]
    tag_problem, checker_problem, he = tag_scene(seed, TAG, setup=setup, n_poses=10,
                                                 sigma_px=0.1)
    res = solve(tag_problem)
    assert len(res.used_frames) == 10
    err, sd = _camera_error(res, he)
    _, sd_checker = _camera_error(solve(checker_problem), he)
    assert err < 3 * sd and sd > 1.4 * sd_checker, (err, sd, sd_checker)


@pytest.mark.parametrize("setup", ["eye-to-hand", "eye-in-hand"])
def test_tags_on_two_planes_solve(setup):
    """Four tags at their poses, two of them on a plane turned 20 deg: corner_points() at the
    solver's scale is the target's real shape, so the solve finds the truth and the scale."""
    tag_problem, _, he = tag_scene(11, MULTI, setup=setup, n_poses=20, nominal_factor=1.02)
    res = solve(tag_problem)
    err, sd = _camera_error(res, he)
    assert err < 3 * sd and err < 1.0, (err, sd)
    assert res.hand_eye.square_size == pytest.approx(0.04 / 1.02, rel=2e-3)


def test_planner_information_keeps_a_multi_tag_layout():
    """The guided capture's information of a candidate pose rebuilds the board at the current
    square size: with the tags' poses kept it is finite and grows with the tags in view."""
    tag_problem, _, _ = tag_scene(11, MULTI, n_poses=5)
    guess = initial_guess(tag_problem)
    model = HandEye(tag_problem.setup, guess.T_mount_camera, guess.T_mount_board,
                    MULTI.square_size, tag_problem.intrinsics)
    T = tag_problem.observations[0].T_base_tcp
    info_all = frame_information(model, MULTI, T, np.arange(16), NoiseModel())
    info_two = frame_information(model, MULTI, T, np.arange(8), NoiseModel())
    assert np.all(np.isfinite(info_all)) and np.trace(info_all) > np.trace(info_two) > 0


def test_checkerboard_frames_still_need_six_corners():
    """The 4-corner minimum is a single tag's: a checkerboard frame with 5 corners is refused
    by PnP as before."""
    _, problem, _ = tag_scene(3, TAG, n_poses=6)
    o = problem.observations[0]
    short = Observation(o.frame_id, o.T_base_tcp, o.corner_ids[:5], o.corners_px[:5])
    p = CalibrationProblem(problem.setup, problem.board, problem.intrinsics,
                           (short,) + problem.observations[1:])
    guess = initial_guess(p)
    assert guess.rejected_frames == ((o.frame_id, "only 5 corners detected; PnP needs at "
                                                  "least 6"),)
