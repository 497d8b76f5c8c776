"""Rigid transforms, in the project's naming convention.

``T_a_b`` is a (4, 4) float64 homogeneous matrix with ``p_a = T_a_b @ p_b``: the pose of frame b
expressed in frame a. Subscripts cancel: ``T_a_c = T_a_b @ T_b_c``. Translations are metres,
angles radians. UR poses ``[x, y, z, rx, ry, rz]`` (rotation vector = axis * angle) and
quaternions ``(x, y, z, w)`` are converted here and only at the edges.
"""

from __future__ import annotations

import numpy as np

from armcal.core.errors import InputError
from armcal.core.rotations import (
    matrix_from_quaternion,
    matrix_from_rotvec,
    quaternion_from_matrix,
    rotvec_from_matrix,
)


def make_T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Build a (4, 4) transform from a (3, 3) rotation and a (3,) translation in metres."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=float)
    T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def invert_T(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (4, 4), or a stack (..., 4, 4), without a general inverse."""
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def T_from_rotvec(rotvec: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(4, 4) transform from a (3,) rotation vector (rad) and a (3,) translation (m)."""
    return make_T(matrix_from_rotvec(np.asarray(rotvec, dtype=float).reshape(3)), t)


def rotvec_of(T: np.ndarray) -> np.ndarray:
    """(3,) rotation vector (axis * angle, rad, angle in [0, pi]) of a (4, 4) transform."""
    return rotvec_from_matrix(np.asarray(T, dtype=float)[:3, :3])


def T_from_ur_pose(pose: np.ndarray) -> np.ndarray:
    """(4, 4) ``T_base_tcp`` from a UR pose ``[x, y, z, rx, ry, rz]`` (m, rotation vector rad)."""
    pose = np.asarray(pose, dtype=float).reshape(6)
    return T_from_rotvec(pose[3:], pose[:3])


def ur_pose_of(T: np.ndarray) -> np.ndarray:
    """UR pose ``[x, y, z, rx, ry, rz]`` (m, rad) of a (4, 4) transform."""
    T = np.asarray(T, dtype=float)
    return np.concatenate([T[:3, 3], rotvec_of(T)])


def T_from_quaternion(q_xyzw: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(4, 4) transform from a Hamilton unit quaternion ``(x, y, z, w)`` and translation (m)."""
    return make_T(matrix_from_quaternion(np.asarray(q_xyzw, dtype=float).reshape(4)), t)


def quaternion_of(T: np.ndarray) -> np.ndarray:
    """Hamilton unit quaternion ``(x, y, z, w)`` of a (4, 4) transform, with w >= 0."""
    return quaternion_from_matrix(np.asarray(T, dtype=float)[:3, :3])


def params_of(T: np.ndarray) -> np.ndarray:
    """(6,) parameters ``[tx, ty, tz, rx, ry, rz]`` (m, rotation vector rad) of a transform."""
    return ur_pose_of(T)


def T_from_params(p: np.ndarray) -> np.ndarray:
    """Inverse of :func:`params_of`: (4, 4) transform from ``[tx, ty, tz, rx, ry, rz]``."""
    return T_from_ur_pose(p)


def rotation_angle_between(T_a: np.ndarray, T_b: np.ndarray) -> float:
    """Angle (rad) of the relative rotation between two transforms' rotation parts.

    ``atan2(|vee(R - R^T)| / 2, (trace R - 1) / 2)``: accurate for small angles too, where the
    arccos of the trace loses everything below ~1e-8 rad to rounding."""
    R = np.asarray(T_a)[:3, :3].T @ np.asarray(T_b)[:3, :3]
    s = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(np.arctan2(s, (np.trace(R) - 1.0) / 2.0))


def check_rigid(T: np.ndarray, what: str, tol: float = 1e-4) -> np.ndarray:
    """Return ``T`` as a (4, 4) float array after checking it is a proper rigid transform.

    Raises :class:`InputError` naming ``what`` (e.g. ``"poses.txt line 3"``) when the shape is
    wrong, a value is not finite, the rotation is not orthonormal within ``tol`` or has
    determinant -1, or the last row is not ``[0, 0, 0, 1]``.
    """
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise InputError(f"{what}: expected a 4x4 transform, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InputError(f"{what}: transform contains NaN or infinity")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-9):
        raise InputError(f"{what}: last row of the 4x4 transform is {T[3].tolist()}, "
                         "expected [0, 0, 0, 1]")
    R = T[:3, :3]
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if err > tol:
        raise InputError(f"{what}: rotation part is not orthonormal (max |R^T R - I| = {err:.3g}; "
                         "is it a rotation matrix, and are rows and columns in the right order?)")
    if np.linalg.det(R) < 0:
        raise InputError(f"{what}: rotation part has determinant -1 (a reflection, not a rotation)")
    return T
