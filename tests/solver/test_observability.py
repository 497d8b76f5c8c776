"""Degenerate data are reported as DegenerateDataError naming what cannot be determined."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from armcal.core.errors import DegenerateDataError
from armcal.core.transforms import invert_T, make_T
from armcal.solver.analysis import analyse
from armcal.solver.camera_model import project_board
from armcal.solver.observability import check_problem, information_report
from armcal.solver.problem import CalibrationProblem, Observation
from armcal.solver.refine import solve


def _problem_from_tool_motions(synthetic_scene, motions, seed=50):
    """A consistent eye-to-hand problem whose tool poses are ``T0 @ m`` for the (4, 4) motions
    ``m`` (tool frame), corners projected from the truth with 0.1 px noise."""
    problem, truth = synthetic_scene(seed, n_poses=3)
    T0 = truth.T_base_tcp[0]
    rng = np.random.default_rng(seed)
    pts = problem.board.corner_points(truth.hand_eye.square_size)
    obs = []
    for k, m in enumerate(motions):
        T = T0 @ m
        he = truth.hand_eye
        px = project_board(invert_T(he.T_mount_camera) @ T @ he.T_mount_board, pts,
                           he.intrinsics)
        px = px + rng.normal(scale=0.1, size=px.shape)
        obs.append(Observation(f"f{k}", T, np.arange(pts.shape[0]), px))
    return CalibrationProblem("eye-to-hand", problem.board, truth.hand_eye.intrinsics, tuple(obs))


def _motion(rotvec_deg, t_mm):
    return make_T(Rotation.from_rotvec(np.deg2rad(rotvec_deg)).as_matrix(), np.array(t_mm) / 1e3)


def test_fewer_than_three_frames(synthetic_scene):
    problem, _ = synthetic_scene(51, n_poses=2)
    with pytest.raises(DegenerateDataError, match="only 2 usable frames.*at least 3"):
        solve(problem)


def test_too_few_frames_left_after_rejection_says_so(synthetic_scene):
    problem, _ = synthetic_scene(0, n_poses=8)
    with pytest.raises(DegenerateDataError, match=r"only 2 frames left to solve on \(8 with >= "
                                                  r"\d+ corners, the others rejected"):
        check_problem(problem, frames=[0, 3])
    with pytest.raises(DegenerateDataError, match=r"only 2 usable frames \(with >= "):
        check_problem(problem.subset([0, 3]))


def test_rotation_about_a_single_axis_names_the_unobservable_translation(synthetic_scene):
    motions = [_motion([0, 0, a], [10 * k, -5 * k, 3 * k])
               for k, a in enumerate([0, 8, -6, 12, 4, -10])]
    problem = _problem_from_tool_motions(synthetic_scene, motions)
    with pytest.raises(DegenerateDataError) as exc:
        solve(problem)
    msg = str(exc.value)
    assert "one axis" in msg and "translation along that axis" in msg
    # the axis is the tool z axis
    assert "[0.00, 0.00, 1.00]" in msg
    assert "\n" not in msg


def test_tiny_rotation_spread(synthetic_scene):
    motions = [_motion(np.array([1, 0.5, -0.7]) * s, [20 * k, 5 * k, -8 * k])
               for k, s in enumerate([0, 1.0, -1.2, 1.5, 0.8])]
    problem = _problem_from_tool_motions(synthetic_scene, motions)
    with pytest.raises(DegenerateDataError, match="rotates by at most .* cannot be separated"):
        solve(problem)


def test_two_axes_are_enough(synthetic_scene):
    motions = [_motion(r, [10 * k, 5 * k, -5 * k])
               for k, r in enumerate([[0, 0, 0], [15, 0, 0], [0, 15, 0], [-10, 0, 5],
                                      [0, -12, -5], [8, 8, 0]])]
    problem = _problem_from_tool_motions(synthetic_scene, motions)
    report = check_problem(problem)
    assert report.n_frames == 6 and report.axis_spread_deg > 45
    res = solve(problem)
    assert res.convergence.converged
    assert analyse(problem, res).observability.weak_parameters == ()


def test_information_report_names_weak_and_missing_parameters():
    names = ["a", "b", "c"]
    A = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 1.0, 1.0001]])  # columns b, c ~ parallel
    rep = information_report(A.T @ A, names)
    assert set(rep.weak_parameters) == {"b", "c"} and rep.inflation["a"] == pytest.approx(1.0)
    assert rep.condition_number > 1e7
    singular = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 1.0, 1.0]])
    with pytest.raises(DegenerateDataError, match="do not determine b, c"):
        information_report(singular, names)


def test_degenerate_subsets_agree_with_check_problem(synthetic_scene):
    """The bootstrap's batch test gives check_problem's verdict on every subset: frames that
    rotate about one axis, by too little, too few frames, and sound subsets mixed."""
    from armcal.solver.observability import degenerate_subsets

    motions = ([_motion([0, 0, a], [a, 0, 0]) for a in (0, 20, 40, 60)]         # about z only
               + [_motion([1, 1, 0], [0, 5, 0]), _motion([0.5, 0, 0.5], [3, 0, 0])]  # tiny
               + [_motion([25, 0, 10], [0, 10, 5]), _motion([0, 30, -20], [5, 0, 10])])
    problem = _problem_from_tool_motions(synthetic_scene, motions)
    rng = np.random.default_rng(0)
    subsets = [[0, 1, 2, 3], [0, 4, 5], [0, 1], [0, 4, 5, 6], [1, 2, 7], list(range(8))]
    subsets += [sorted(set(rng.integers(0, 8, rng.integers(2, 9)).tolist())) for _ in range(40)]
    expected = []
    for frames in subsets:
        try:
            check_problem(problem, frames=frames)
            expected.append(False)
        except DegenerateDataError:
            expected.append(True)
    assert degenerate_subsets(problem, subsets).tolist() == expected
    assert any(expected) and not all(expected)   # both verdicts occur
