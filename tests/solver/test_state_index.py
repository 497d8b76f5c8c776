"""The named positions of the parameter vector (solver/state_index.py) are where the residual
layout, the result's parameters and its names put each unknown."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.core.transforms import rotvec_of
from armcal.solver.problem import SolveOptions, parameter_names
from armcal.solver.refine import solve
from armcal.solver.residuals import (
    corrections_of,
    intrinsics_params,
    make_layout,
    start_vector,
    transforms_of,
)
from armcal.solver.robot_sigma import RobotSigma
from armcal.solver.state_index import N_TRANSFORMS_AND_SCALE, StateIndex


@pytest.mark.parametrize("intrinsics", [False, True])
def test_the_index_finds_every_part_of_the_start_vector(synthetic_scene, intrinsics):
    problem, truth = synthetic_scene(40, n_poses=4)
    sigma = RobotSigma(2e-4, 3e-4)
    L = make_layout(problem, corrections=True, refine_intrinsics=intrinsics, robot_sigma=sigma)
    he = truth.hand_eye
    theta = start_vector(L, he.T_mount_camera, he.T_mount_board, 1.01 * L.s0, truth.delta)
    ix = L.index
    assert theta.size == ix.n_params == L.n_params
    assert ix.n_global == N_TRANSFORMS_AND_SCALE + L.n_intr
    np.testing.assert_array_equal(theta[ix.camera_translation], he.T_mount_camera[:3, 3])
    np.testing.assert_allclose(theta[ix.camera_rotation], rotvec_of(he.T_mount_camera))
    np.testing.assert_array_equal(theta[ix.board_translation], he.T_mount_board[:3, 3])
    np.testing.assert_allclose(theta[ix.board_rotation], rotvec_of(he.T_mount_board))
    assert theta[ix.scale] == pytest.approx(1.01)
    np.testing.assert_array_equal(theta[ix.intrinsics],
                                  intrinsics_params(L.intrinsics) if intrinsics else [])
    for k in range(L.n_frames):
        np.testing.assert_allclose(theta[ix.correction(k)] * sigma.per_axis(), truth.delta[k])
    np.testing.assert_allclose(corrections_of(L, theta), truth.delta)
    X, Y = transforms_of(theta)
    np.testing.assert_allclose(X, he.T_mount_camera, atol=1e-12)
    np.testing.assert_allclose(Y, he.T_mount_board, atol=1e-12)
    assert (ix.k3 is not None) == intrinsics
    if intrinsics:
        assert ix.names(problem.setup)[ix.k3] == "k3"


def test_the_names_and_the_results_parameters_follow_the_index(synthetic_scene):
    problem, _ = synthetic_scene(36, n_poses=12)
    res = solve(problem, SolveOptions(refine_intrinsics=True))
    ix = StateIndex(len(res.parameter_names) - N_TRANSFORMS_AND_SCALE)
    assert res.parameter_names == ix.names(problem.setup)
    assert res.parameter_names[:N_TRANSFORMS_AND_SCALE] == parameter_names(problem.setup)
    assert res.parameter_names[ix.scale] == "square_size"
    assert res.parameters[ix.scale] == res.hand_eye.square_size
    assert res.parameter_names[ix.intrinsics][:4] == ("fx", "fy", "cx", "cy")
    K = res.hand_eye.intrinsics.K
    np.testing.assert_array_equal(res.parameters[ix.intrinsics][:4],
                                  [K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
    np.testing.assert_array_equal(res.parameters[ix.camera_translation],
                                  res.hand_eye.T_mount_camera[:3, 3])
    assert res.covariance.shape == (ix.n_global, ix.n_global)
