"""The robot pose model is chosen by cross-validation (armcal.solver.model_choice): per-frame
pose corrections where the arm's errors are independent from frame to frame, the poses as
reported where the corrections only absorb corner noise.

Scenes (margins measured on seeds 0-3): independent pose noise of 2 mm / 0.1 deg per axis: the
corrections predict held-out frames 6-13 % better. An exact arm with 1 px corner noise solved
under a deliberately loose, fixed pose prior (20 mm / 2 deg): the corrections soak up the noise
and the poses as reported predict 9-42 % better; both beyond the 5 % margin.
"""

from __future__ import annotations

import numpy as np
import pytest

from armcal.core.transforms import rotation_angle_between
from armcal.solver.analysis import PoseModelChoice
from armcal.solver.model_choice import MARGIN, choose_pose_model
from armcal.solver.problem import SolveOptions
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene


def _camera_error_mm(result, truth) -> float:
    X, X_true = result.hand_eye.T_mount_camera, truth.hand_eye.T_mount_camera
    return float(np.linalg.norm(X[:3, 3] - X_true[:3, 3]) * 1e3)


@pytest.mark.parametrize("seed", [0, 1])
def test_independent_pose_noise_keeps_the_corrections(seed):
    config = SceneConfig(robot_sigma_translation_m=2e-3, robot_sigma_rotation_rad=np.deg2rad(0.1),
                         corner_sigma_px=0.1)
    problem, _ = make_scene(seed, config)
    robust = solve(problem, SolveOptions())
    choice = choose_pose_model(problem, robust, folds=5, seed=0)
    assert choice.chosen == "pose corrections"
    assert choice.held_out_exact_px > choice.held_out_corrections_px
    np.testing.assert_array_equal(choice.fit.parameters, robust.parameters)
    assert choice.problem is problem
    assert choice.record == PoseModelChoice("pose corrections", choice.held_out_corrections_px,
                                            choice.held_out_exact_px)
    assert "per-frame corrections" in choice.note


@pytest.mark.parametrize("seed", [0, 1])
def test_corrections_that_only_absorb_noise_give_way_to_the_poses_as_reported(seed):
    config = SceneConfig(robot_sigma_translation_m=0.0, robot_sigma_rotation_rad=0.0,
                         corner_sigma_px=1.0, n_poses=15)
    loose = SolveOptions(estimate_robot_sigma=False, robot_sigma_translation_m=0.02,
                         robot_sigma_rotation_rad=float(np.deg2rad(2.0)))
    problem, truth = make_scene(seed, config)
    robust = solve(problem, loose)
    choice = choose_pose_model(problem, robust, folds=5, seed=0)
    assert choice.chosen == "poses as reported"
    assert choice.held_out_exact_px < (1 - MARGIN) * choice.held_out_corrections_px
    result = choice.fit
    assert result.cost == "plain"
    assert not np.any(result.corrections_theta)
    # the correction model's level of the arm is kept for the error bars' floor
    assert result.arm_level == robust.robot_sigma
    assert choice.record.chosen == "poses as reported"
    assert any("poses as reported predict frames left out better" in w for w in choice.findings)
    assert result.frames.rejected == robust.frames.rejected
    assert choice.cross_validation.in_sample_rms_px == pytest.approx(result.residuals.rms_px)
    assert len(choice.problem.observations) == len(robust.used_frames)
    # on this arm the exact-pose model is the true one: it is at least as close to the truth
    assert _camera_error_mm(result, truth) <= _camera_error_mm(robust, truth) * 1.05
    assert np.degrees(rotation_angle_between(result.hand_eye.T_mount_camera,
                                             truth.hand_eye.T_mount_camera)) < 0.5
