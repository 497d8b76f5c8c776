"""The ground floor's rotation conversions against scipy's (the reference they replace on the
paths that must not load scipy), including the edge cases: identity, tiny angles, angles at
and next to pi, and matrices that are slightly off orthonormal."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from armcal.core import rotations as rot
from armcal.core.transforms import T_from_quaternion, T_from_ur_pose, quaternion_of, ur_pose_of


def _rotvecs() -> np.ndarray:
    rng = np.random.default_rng(3)
    random = Rotation.random(2000, random_state=4).as_rotvec()
    axes = np.eye(3)
    edge = np.concatenate([np.zeros((1, 3)), rng.normal(size=(20, 3)) * 1e-9,
                           rng.normal(size=(20, 3)) * 1e-5, rng.normal(size=(20, 3)) * 1e-3,
                           axes * np.pi, axes * (np.pi - 1e-7),
                           rng.normal(size=(20, 3))])
    return np.concatenate([random, edge])


def test_rotation_vector_to_matrix_matches_scipy_everywhere():
    r = _rotvecs()
    assert np.abs(rot.matrix_from_rotvec(r) - Rotation.from_rotvec(r).as_matrix()).max() < 4e-15


def test_matrix_to_rotation_vector_matches_scipy_below_pi_and_round_trips_at_pi():
    r = _rotvecs()
    R = Rotation.from_rotvec(r).as_matrix()
    mine = rot.rotvec_from_matrix(R)
    angle = np.linalg.norm(Rotation.from_matrix(R).as_rotvec(), axis=1)
    below = angle < np.pi - 1e-6
    assert np.abs(mine[below] - Rotation.from_matrix(R[below]).as_rotvec()).max() < 1e-14
    # at pi, r and -r are the same rotation: the round trip must give the matrix back
    assert np.abs(rot.matrix_from_rotvec(mine) - R).max() < 1e-14
    assert np.all(np.linalg.norm(mine, axis=1) <= np.pi + 1e-12)


def test_quaternions_match_scipy_with_w_non_negative():
    R = Rotation.from_rotvec(_rotvecs()).as_matrix()
    q = rot.quaternion_from_matrix(R)
    ref = Rotation.from_matrix(R).as_quat()
    assert np.all(q[:, 3] >= 0)
    assert np.abs(np.abs(np.sum(q * ref, axis=1)) - 1).max() < 1e-14   # same up to sign
    assert np.abs(rot.matrix_from_quaternion(ref) - R).max() < 4e-15


def test_a_slightly_non_orthonormal_matrix_gives_the_nearby_rotation():
    rng = np.random.default_rng(5)
    R = Rotation.random(200, random_state=6).as_matrix()
    noisy = R + rng.normal(size=R.shape) * 1e-6
    err = np.linalg.norm(rot.rotvec_from_matrix(noisy) - rot.rotvec_from_matrix(R), axis=1)
    assert err.max() < 2e-5   # rounding of a 1e-6 perturbation, not a different rotation


@pytest.mark.parametrize("pose", [[0.1, -0.2, 0.3, 0.0, 0.0, 0.0],
                                  [0.4, 0.1, -0.2, 1.2, -0.3, 2.9],
                                  [0.0, 0.0, 0.5, np.pi, 0.0, 0.0]])
def test_ur_poses_and_quaternions_round_trip(pose):
    T = T_from_ur_pose(pose)
    assert np.allclose(T_from_ur_pose(ur_pose_of(T)), T, atol=1e-14)
    assert np.allclose(T_from_quaternion(quaternion_of(T), T[:3, 3]), T, atol=1e-14)
    assert np.allclose(T[:3, :3], Rotation.from_rotvec(pose[3:]).as_matrix(), atol=1e-15)
