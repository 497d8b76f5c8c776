"""Rotation conversions in plain numpy (rotation vectors, matrices, quaternions), batched.

The ground floor's own, so that the commands that only read images and poses (``import``,
``plan``, detection workers) do not load scipy (whose ``spatial`` package costs ~0.2 s at start).
The formulas are the standard ones:

- rotation vector -> matrix: Rodrigues, ``I + a [r]x + b [r]x^2`` with ``a = sin t / t``,
  ``b = (1 - cos t) / t^2`` (Taylor series below 1e-4 rad);
- matrix -> quaternion: Shepperd's method (the largest of ``|w|, |x|, |y|, |z|`` is computed
  from the trace or a diagonal entry, the others from off-diagonal sums), normalised, so a
  slightly non-orthonormal matrix gives the nearest unit quaternion's rotation;
- quaternion -> rotation vector: angle ``2 atan2(|v|, w)`` with ``w >= 0`` (angle in [0, pi]).

Quaternions are Hamilton ``(x, y, z, w)``. Shapes: ``(..., 3)`` vectors, ``(..., 3, 3)``
matrices, ``(..., 4)`` quaternions; float64 out.
"""

from __future__ import annotations

import numpy as np

#: Below this angle (rad) the series forms are used (their error is ~t^4 / 5040 relative).
SMALL_ANGLE = 1e-4


def hat(v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) skew matrices ``[v]_x`` of (..., 3) vectors."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def matrix_from_rotvec(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of (..., 3) rotation vectors (axis * angle, rad)."""
    r = np.asarray(r, dtype=float)
    t2 = np.sum(r * r, axis=-1)[..., None, None]
    t = np.sqrt(t2)
    small = t < SMALL_ANGLE
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / (ts * ts))
    H = hat(r)
    return np.eye(3) + a * H + b * (H @ H)


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions ``(x, y, z, w)`` with ``w >= 0`` of (..., 3, 3) rotations."""
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    M = R.reshape(-1, 3, 3)
    d = np.stack([M[:, 0, 0], M[:, 1, 1], M[:, 2, 2], M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2]],
                 axis=1)
    k = np.argmax(d, axis=1)
    q = np.empty((M.shape[0], 4))
    w = k == 3                                     # the trace is largest: w first
    if np.any(w):
        m = M[w]
        q[w] = np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0],
                         m[:, 1, 0] - m[:, 0, 1], 1.0 + d[w, 3]], axis=1)
    for i in range(3):                             # diagonal entry i largest: q_i first
        sel = k == i
        if not np.any(sel):
            continue
        j, k2 = (i + 1) % 3, (i + 2) % 3
        m = M[sel]
        qi = np.empty((m.shape[0], 4))
        qi[:, i] = 1.0 - d[sel, 3] + 2.0 * m[:, i, i]
        qi[:, j] = m[:, j, i] + m[:, i, j]
        qi[:, k2] = m[:, k2, i] + m[:, i, k2]
        qi[:, 3] = m[:, k2, j] - m[:, j, k2]
        q[sel] = qi
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0
    return q.reshape(shape + (4,))


def matrix_from_quaternion(q: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of (..., 4) quaternions ``(x, y, z, w)`` (normalised
    here; a zero quaternion gives NaN)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def rotvec_from_quaternion(q: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors (angle in [0, pi]) of (..., 4) unit quaternions (x, y, z, w)."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., 3:4] < 0, -q, q)
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 3])
    small = angle < SMALL_ANGLE
    a2 = angle * angle
    # angle / sin(angle / 2), and its series near 0 (s -> 0 there)
    scale = np.where(small, 2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0,
                     angle / np.sin(np.where(small, 1.0, angle) / 2.0))
    return scale[..., None] * v


def rotvec_from_matrix(R: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors (angle in [0, pi]) of (..., 3, 3) rotation matrices."""
    return rotvec_from_quaternion(quaternion_from_matrix(R))
