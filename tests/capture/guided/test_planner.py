"""Pose planning: the board stays in view, limits hold, rotations span two axes, plans are data."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.capture.guided.planner import (
    Plan,
    PlanSettings,
    board_in_view,
    motion_cost,
    order_poses,
    plan_poses,
)
from armcal.core.errors import DegenerateDataError, InputError
from armcal.drivers.settings import MotionLimits
from armcal.solver.camera_model import project_board
from armcal.solver.observability import relative_rotations


@pytest.fixture(scope="module")
def setting(sim_scene):
    truth = sim_scene.truth
    estimate = truth.hand_eye
    return estimate, sim_scene.cfg


def test_every_pose_shows_the_whole_board_inside_the_limits(setting):
    estimate, cfg = setting
    settings = PlanSettings(n_poses=20, seed=2)
    plan = plan_poses(estimate, cfg.board, cfg.robot.start_pose, cfg.robot.limits, settings)
    assert len(plan.poses) == 20
    pts = cfg.board.corner_points(estimate.square_size)
    for pose in plan.poses:
        px = project_board(estimate.T_camera_board(pose.T_base_tcp), pts, estimate.intrinsics)
        assert np.all(px >= settings.margin_px - 1e-6)
        assert np.all(px[:, 0] <= estimate.intrinsics.width - settings.margin_px + 1e-6)
        assert np.all(px[:, 1] <= estimate.intrinsics.height - settings.margin_px + 1e-6)
        assert cfg.robot.limits.contains(pose.T_base_tcp)
        assert pose.tilt_deg <= settings.max_tilt_deg + 1e-9


def test_poses_spread_over_image_depth_and_two_rotation_axes(setting):
    estimate, cfg = setting
    plan = plan_poses(estimate, cfg.board, cfg.robot.start_pose, cfg.robot.limits,
                      PlanSettings(n_poses=18, seed=5))
    assert len({p.image_cell for p in plan.poses}) == 9  # every cell of the 3x3 grid
    depths = np.array([p.depth_m for p in plan.poses])
    assert depths.max() - depths.min() > 0.15
    angles, axes = relative_rotations(np.array([p.T_base_tcp for p in plan.poses]))
    big = axes[angles > np.radians(10)]
    # the relative rotation axes are not all parallel: the smallest singular value of the axis
    # set is far from zero (a one-axis plan gives ~0)
    assert np.linalg.svd(big, compute_uv=False)[1] > 0.3 * np.sqrt(len(big))


def test_unreachable_targets_are_left_out(setting):
    estimate, cfg = setting
    refused = []

    def is_allowed(T):  # an arm that cannot reach y > 0.1 m
        if T[1, 3] > 0.1:
            refused.append(T)
            return "no IK solution"
        return None

    plan = plan_poses(estimate, cfg.board, cfg.robot.start_pose, cfg.robot.limits,
                      PlanSettings(n_poses=10, seed=3), is_allowed=is_allowed)
    assert refused, "the check was never exercised"
    assert all(p.T_base_tcp[1, 3] <= 0.1 for p in plan.poses)


def test_impossible_limits_are_reported(setting):
    estimate, cfg = setting
    tiny = MotionLimits([0.0, 0.0, 0.0], [0.01, 0.01, 0.01])
    with pytest.raises(DegenerateDataError, match=r"outside workspace"):
        plan_poses(estimate, cfg.board, cfg.robot.start_pose, tiny, PlanSettings(n_poses=5))


def test_order_keeps_motions_short(setting):
    estimate, cfg = setting
    plan = plan_poses(estimate, cfg.board, cfg.robot.start_pose, cfg.robot.limits,
                      PlanSettings(n_poses=20, seed=8))

    def tour(poses):
        points = [cfg.robot.start_pose] + [p.T_base_tcp for p in poses]
        return sum(motion_cost(a, b) for a, b in zip(points, points[1:]))

    shuffled = list(plan.poses)
    np.random.default_rng(0).shuffle(shuffled)
    assert tour(plan.poses) < tour(shuffled)
    assert [p.index for p in order_poses(shuffled, cfg.robot.start_pose)] == list(range(20))


def test_plan_is_data_round_trip(setting):
    estimate, cfg = setting
    plan = plan_poses(estimate, cfg.board, cfg.robot.start_pose, cfg.robot.limits,
                      PlanSettings(n_poses=6, seed=1))
    again = Plan.from_dict(plan.to_dict(), "plan.yaml")
    assert len(again.poses) == 6 and again.settings == plan.settings
    for a, b in zip(plan.poses, again.poses):
        np.testing.assert_allclose(a.T_base_tcp, b.T_base_tcp)


def test_board_behind_or_edge_on_is_not_in_view(setting):
    estimate, cfg = setting
    T = estimate.T_camera_board(cfg.robot.start_pose)
    assert board_in_view(T, cfg.board, estimate.intrinsics, estimate.square_size, 10)
    flipped = T.copy()
    flipped[:3, :3] = T[:3, :3] @ np.diag([1, -1, -1])  # seen from the back
    assert not board_in_view(flipped, cfg.board, estimate.intrinsics, estimate.square_size, 10)


@pytest.mark.parametrize("data, message", [
    ({"n_poses": 2}, "^cell.yaml: plan: 'n_poses' must be an integer >= 3, got 2$"),
    ({"n_poses": "many"}, "^cell.yaml: plan: 'n_poses' must be an integer >= 3, got 'many'$"),
    ({"max_tilt_deg": 95}, "'max_tilt_deg' must be a number > 0 and <= 80, got 95$"),
    ({"depth_range": [1.2, 1.5]}, r"'depth_range' must be \[low <= 1, high >= 1\]"),
    ({"poses": 3}, r"unknown key 'poses' \(did you mean 'n_poses'\?"),
])
def test_bad_plan_settings_name_the_key(data, message):
    with pytest.raises(InputError, match=message):
        PlanSettings.from_dict(data, "cell.yaml: plan")
