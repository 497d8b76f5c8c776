"""Vectorised reprojection residuals and their analytic, sparse Jacobian.

The parameter vector ``theta`` (all float64) is laid out as (named positions:
:class:`armcal.solver.state_index.StateIndex`, ``Layout.index``)::

    [ x (6) | y (6) | s_ratio (1) | intrinsics (n_intr, optional) | delta' (6 F, optional) ]

- ``x`` = ``[t, r]`` of the camera-side transform X (``T_base_camera`` eye-to-hand,
  ``T_tcp_camera`` eye-in-hand): translation (m), rotation vector (rad).
- ``y`` = ``[t, r]`` of the board-side transform Y (``T_tcp_board`` / ``T_base_board``).
- ``s_ratio`` = square size / nominal square size (dimensionless, about 1).
- intrinsics (only when refined): ``fx/fx0, fy/fy0, cx/fx0, cy/fy0, dist...`` (dist as is).
- ``delta'`` (only with the robot pose noise model): per-frame tool pose corrections in units of
  their prior sigma, ``delta = delta' * (st, st, st, sr, sr, sr)``, ``delta = (rho (m), phi (rad))``
  in the reported tcp frame, ``T_base_tcp_true = T_base_tcp_reported @ make_T(Exp(phi), rho)``.

Residuals: ``(pixel_model - pixel_detected) / sigma_px`` for every corner (x then y, corner order
of the layout), then ``delta'`` (the prior ``delta / sigma``, when corrections are modelled), then
one row ``(theta[j] - prior_mean[j]) / prior_sigma[j]`` per global parameter with a Gaussian prior
(the square size's tolerance, factory intrinsics; ``Layout.prior_index``).
Everything is computed for all corners of all frames at once (no Python loop over corners or
frames); OpenCV's ``projectPoints`` gives the distortion and its derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import cv2
import numpy as np
import scipy.sparse as sp
from scipy.spatial.transform import Rotation

from armcal.core.rotations import hat
from armcal.core.transforms import invert_T, make_T
from armcal.solver.camera_model import Intrinsics
from armcal.solver.problem import CalibrationProblem
from armcal.solver.robot_sigma import RobotSigma
from armcal.solver.segments import blocks, row_slots, unblock
from armcal.solver.state_index import StateIndex


def right_jacobian(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) right Jacobian of SO(3): ``Exp(r + dr) ~= Exp(r) Exp(J_r(r) dr)``."""
    r = np.asarray(r, dtype=float)
    th = np.linalg.norm(r, axis=-1)[..., None, None]
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    b = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    H = hat(r)
    return np.eye(3) - a * H + b * (H @ H)


def left_jacobian(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) left Jacobian of SO(3): ``Exp(r + dr) ~= Exp(J_l(r) dr) Exp(r)``."""
    return right_jacobian(-np.asarray(r, dtype=float))


def rotmats(r: np.ndarray) -> np.ndarray:
    """(F, 3, 3) rotation matrices of (F, 3) rotation vectors."""
    return Rotation.from_rotvec(np.asarray(r, dtype=float).reshape(-1, 3)).as_matrix()


@dataclass(frozen=True)
class Layout:
    """All corners of the used frames, flattened, plus what the parameter vector holds.

    Attributes:
        setup: ``"eye-to-hand"`` or ``"eye-in-hand"``.
        frame_ids: (F,) ids of the used frames, in order.
        frame_index: (P,) frame number of every corner.
        corner_ids: (P,) board corner id of every corner.
        grid: (P, 3) board coordinates of every corner for a square size of 1 (``(i, j, 0)``).
        obs_px: (P, 2) detected pixels.
        R_m, t_m: (F, 3, 3), (F, 3) reported ``T_base_tcp`` of every frame.
        s0: nominal square size (m).
        intrinsics: camera model (the starting one when refined).
        refine_intrinsics: intrinsics are parameters.
        corrections: per-frame robot pose corrections are parameters.
        sigma_px: corner noise per coordinate (px).
        robot_sigma: robot pose prior sigmas (m, rad per axis).
        prior_mean, prior_sigma: (index.n_global,) Gaussian priors on the global parameters in
            ``theta`` units (``s_ratio``, scaled intrinsics); ``inf`` sigma = no prior; None:
            no priors at all.
    """

    setup: str
    frame_ids: tuple
    frame_index: np.ndarray
    corner_ids: np.ndarray
    grid: np.ndarray
    obs_px: np.ndarray
    R_m: np.ndarray
    t_m: np.ndarray
    s0: float
    intrinsics: Intrinsics
    refine_intrinsics: bool = False
    corrections: bool = False
    sigma_px: float = 1.0
    robot_sigma: RobotSigma = RobotSigma(5e-5, 1.7e-4)
    prior_mean: np.ndarray | None = None
    prior_sigma: np.ndarray | None = None

    @property
    def prior_index(self) -> np.ndarray:
        """Indices of the global parameters that carry a prior row (in row order)."""
        if self.prior_sigma is None:
            return np.zeros(0, dtype=int)
        return np.flatnonzero(np.isfinite(np.asarray(self.prior_sigma)[self.index.globals]))

    @property
    def n_frames(self) -> int:
        return len(self.frame_ids)

    @cached_property
    def point_slots(self) -> tuple[int, np.ndarray | None]:
        """:func:`armcal.solver.segments.row_slots` of the corners: the most corners of a frame
        and each corner's slot in (F, most) blocks (None: every frame has that many)."""
        return row_slots(self.frame_index, self.n_frames)

    @property
    def points_per_frame(self) -> int:
        """Corners per frame when every frame has the same number (their rows are then (F, n)
        blocks as they are); 0 otherwise (blocks padded with zero rows)."""
        longest, slots = self.point_slots
        return longest if slots is None else 0

    @property
    def n_points(self) -> int:
        return self.frame_index.size

    @property
    def n_intr(self) -> int:
        return 4 + self.intrinsics.dist.size if self.refine_intrinsics else 0

    @cached_property
    def index(self) -> StateIndex:
        """Where each unknown sits in ``theta``."""
        return StateIndex(self.n_intr, self.n_frames if self.corrections else 0)

    @property
    def n_params(self) -> int:
        return self.index.n_params

    @property
    def n_residuals(self) -> int:
        return (2 * self.n_points + (6 * self.n_frames if self.corrections else 0)
                + self.prior_index.size)

    def prior_rows(self, theta: np.ndarray) -> np.ndarray:
        """(G,) residual rows of the global priors at ``theta``."""
        idx = self.prior_index
        if idx.size == 0:
            return np.zeros(0)
        return (theta[idx] - self.prior_mean[idx]) / self.prior_sigma[idx]

    def prior_jacobian(self, gidx: np.ndarray) -> np.ndarray:
        """(G, len(gidx)) Jacobian of the prior rows w.r.t. the parameters ``theta[gidx]``."""
        idx = self.prior_index
        J = np.zeros((idx.size, len(gidx)))
        col = {int(g): k for k, g in enumerate(gidx)}
        for row, j in enumerate(idx):
            if int(j) in col:
                J[row, col[int(j)]] = 1.0 / self.prior_sigma[j]
        return J

    def with_(self, **kw) -> Layout:
        return replace(self, **kw)


def make_layout(problem: CalibrationProblem, frames=None, point_mask=None, **kw) -> Layout:
    """Flatten ``problem`` (restricted to observation indices ``frames``; corners where the
    per-frame boolean arrays ``point_mask[i]`` are False are left out) into a :class:`Layout`.
    Keyword arguments set the other :class:`Layout` fields."""
    frames = range(len(problem.observations)) if frames is None else list(frames)
    unit = problem.board.corner_points(1.0)
    fidx, cids, px, Ts, fids = [], [], [], [], []
    for n, i in enumerate(frames):
        o = problem.observations[i]
        keep = np.ones(o.corner_ids.size, bool) if point_mask is None else point_mask[n]
        fidx.append(np.full(int(keep.sum()), n))
        cids.append(o.corner_ids[keep])
        px.append(o.corners_px[keep])
        Ts.append(o.T_base_tcp)
        fids.append(o.frame_id)
    Ts = np.array(Ts).reshape(-1, 4, 4)
    cids = np.concatenate(cids) if cids else np.zeros(0, np.int64)
    return Layout(problem.setup, tuple(fids),
                  np.concatenate(fidx) if fidx else np.zeros(0, int), cids, unit[cids],
                  np.concatenate(px) if px else np.zeros((0, 2)), Ts[:, :3, :3], Ts[:, :3, 3],
                  float(problem.board.square_size), problem.intrinsics, **kw)


def intrinsics_params(intr: Intrinsics) -> np.ndarray:
    """Scaled intrinsics ``fx/fx0, fy/fy0, cx/fx0, cy/fy0, dist`` (at the start: 1, 1, ...)."""
    K = intr.K
    return np.concatenate([[1.0, 1.0, K[0, 2] / K[0, 0], K[1, 2] / K[1, 1]], intr.dist])


def intrinsics_of(layout: Layout, theta: np.ndarray) -> Intrinsics:
    """The camera model that ``theta`` describes (the layout's own when not refined)."""
    intr = layout.intrinsics
    if not layout.refine_intrinsics:
        return intr
    q = theta[layout.index.intrinsics]
    fx0, fy0 = intr.K[0, 0], intr.K[1, 1]
    K = np.array([[q[0] * fx0, 0.0, q[2] * fx0], [0.0, q[1] * fy0, q[3] * fy0], [0, 0, 1.0]])
    return Intrinsics(intr.width, intr.height, K, q[4:].copy())


def corrections_of(layout: Layout, theta: np.ndarray) -> np.ndarray:
    """(F, 6) robot pose corrections ``(rho m, phi rad)`` held in ``theta`` (zeros if none)."""
    if not layout.corrections:
        return np.zeros((layout.n_frames, 6))
    return theta[layout.index.corrections].reshape(-1, 6) * layout.robot_sigma.per_axis()


def transforms_of(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X, Y) as (4, 4) from the ``camera`` and ``board`` entries of ``theta``."""
    ix = StateIndex
    X = make_T(rotmats(theta[ix.camera_rotation])[0], theta[ix.camera_translation])
    Y = make_T(rotmats(theta[ix.board_rotation])[0], theta[ix.board_translation])
    return X, Y


def robot_chain(layout: Layout, delta: np.ndarray):
    """Per-frame ``A`` (frame after Y -> parent frame of X) with corrections ``delta`` (F, 6).

    Returns ``R_A`` (F, 3, 3), ``t_A`` (F, 3), ``R_E`` (F, 3, 3)."""
    R_E = rotmats(delta[:, 3:])
    rho = delta[:, :3]
    R_m, t_m = layout.R_m, layout.t_m
    if layout.setup == "eye-to-hand":          # A = T_base_tcp @ E
        R_A = R_m @ R_E
        t_A = np.einsum("fij,fj->fi", R_m, rho) + t_m
    else:                                       # A = inv(E) @ inv(T_base_tcp)
        R_Et = np.swapaxes(R_E, 1, 2)
        R_A = R_Et @ np.swapaxes(R_m, 1, 2)
        t_A = -np.einsum("fij,fj->fi", R_Et, np.einsum("fji,fj->fi", R_m, t_m) + rho)
    return R_A, t_A, R_E


def camera_board_poses(layout: Layout, theta: np.ndarray) -> np.ndarray:
    """(F, 4, 4) ``T_camera_board`` of every frame under ``theta`` (metres; board at s = 1)."""
    X, Y = transforms_of(theta)
    R_A, t_A, _ = robot_chain(layout, corrections_of(layout, theta))
    A = np.zeros((layout.n_frames, 4, 4))
    A[:, :3, :3], A[:, :3, 3], A[:, 3, 3] = R_A, t_A, 1.0
    return invert_T(X) @ A @ Y


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products ``a x b`` of (P, k, 3) and (P, 3): ``a @ hat(b)`` per row."""
    b = b[:, None, :]
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _times(A: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``A @ M`` for (P, k, 3) ``A`` and one (3, m) ``M``, as one 2-D product (numpy's
    broadcast over P small products is ~7x slower)."""
    return (A.reshape(-1, A.shape[-1]) @ M).reshape(*A.shape[:-1], M.shape[-1])


def _by_frame(layout: Layout, A: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``A[p] @ M[frame of p]`` for (P, k, 3) ``A`` and (F, 3, m) ``M``: one batched product
    of (F, n k, 3) per-frame blocks (:mod:`armcal.solver.segments`)."""
    F = layout.n_frames
    if F == 0 or A.shape[0] == 0:
        return A @ M[layout.frame_index]
    longest, slots = layout.point_slots
    k = A.shape[1]
    out = blocks(A, F, longest, slots).reshape(F, longest * k, A.shape[-1]) @ M
    return unblock(out.reshape(F, longest, k, M.shape[-1]), slots)


def evaluate(layout: Layout, theta: np.ndarray, jacobian: bool | str = False):
    """Residuals (n_residuals,) and, if asked, the Jacobian's dense blocks of the corner rows:
    ``D_global`` (2P, index.n_global) and ``D_delta`` (2P, 6) (the corner rows' derivatives with
    respect to their own frame's six ``delta'``; None without corrections). The prior rows'
    Jacobian is the identity on the ``delta'`` columns. ``jacobian="delta"`` computes only
    ``D_delta`` (``D_global`` is None)."""
    theta = np.asarray(theta, dtype=float)
    fi, ix = layout.frame_index, layout.index
    R_X, R_Y = rotmats(theta[ix.camera_rotation])[0], rotmats(theta[ix.board_rotation])[0]
    t_X, t_Y = theta[ix.camera_translation], theta[ix.board_translation]
    s = theta[ix.scale] * layout.s0
    delta = corrections_of(layout, theta)
    R_A, t_A, R_E = robot_chain(layout, delta)
    intr = intrinsics_of(layout, theta)
    v = s * layout.grid                                   # board frame (P, 3)
    q_Y = v @ R_Y.T + t_Y                                 # middle frame
    q_mid = _by_frame(layout, q_Y[:, None, :], np.swapaxes(R_A, 1, 2))[:, 0, :] + t_A[fi]
    p = (q_mid - t_X) @ R_X                               # camera frame: R_X^T (q - t_X)
    pix, J_cv = cv2.projectPoints(p.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), intr.K,
                                  intr.dist)
    r_corner = ((pix.reshape(-1, 2) - layout.obs_px) / layout.sigma_px).ravel()
    r = r_corner
    if layout.corrections:
        r = np.concatenate([r_corner, theta[ix.corrections]])
    if layout.prior_index.size:
        r = np.concatenate([r, layout.prior_rows(theta)])
    if not jacobian:
        return r
    P = layout.n_points
    J_cv = J_cv.reshape(P, 2, -1) / layout.sigma_px
    Jp = J_cv[:, :, 3:6]                                  # d pixel / d p_camera (P, 2, 3)
    R_Xt = R_X.T
    R_XA = R_Xt @ R_A                                     # (F, 3, 3)
    J_mid = _times(Jp, R_Xt)                              # d pixel / d q_mid (P, 2, 3)
    J_Y = _by_frame(layout, Jp, R_XA)                     # d pixel / d q_Y = d / d t_Y
    D_delta = None
    if layout.corrections:
        Jr_E = right_jacobian(delta[:, 3:])
        if layout.setup == "eye-to-hand":
            d_rho = _by_frame(layout, J_mid, layout.R_m)
            d_phi = -_by_frame(layout, _cross(J_Y, q_Y), Jr_E)
        else:
            d_rho = -_by_frame(layout, J_mid, np.swapaxes(R_E, 1, 2))
            d_phi = _by_frame(layout, _cross(J_mid, q_mid), Jr_E)
        robot = layout.robot_sigma
        D_delta = np.concatenate([d_rho * robot.translation_m, d_phi * robot.rotation_rad],
                                 axis=2).reshape(2 * P, 6)
    if jacobian == "delta":
        return r, None, D_delta
    J_b = _times(J_Y, R_Y)                                # d pixel / d (board point)
    cols = [-J_mid,                                                        # t_X
            _times(_cross(Jp, p), right_jacobian(theta[ix.camera_rotation])),  # r_X
            J_Y,                                                           # t_Y
            -_times(_cross(J_b, v), right_jacobian(theta[ix.board_rotation])),  # r_Y
            np.einsum("pij,pj->pi", J_b, layout.grid)[:, :, None] * layout.s0]   # s ratio
    if layout.refine_intrinsics:
        fx0, fy0 = layout.intrinsics.K[0, 0], layout.intrinsics.K[1, 1]
        cols.append(J_cv[:, :, 6:10] * np.array([fx0, fy0, fx0, fy0]))
        cols.append(J_cv[:, :, 10:])
    D_global = np.concatenate(cols, axis=2).reshape(2 * P, -1)
    return r, D_global, D_delta


def sparse_jacobian(layout: Layout, theta: np.ndarray) -> sp.csr_matrix:
    """The full Jacobian (n_residuals, n_params) of :func:`evaluate` as a CSR matrix."""
    _, D_global, D_delta = evaluate(layout, theta, jacobian=True)
    data = D_global if D_delta is None else np.concatenate([D_global, D_delta], axis=1)
    P, F = layout.n_points, layout.n_frames
    ng = layout.index.n_global
    k = data.shape[1]
    idx = np.broadcast_to(np.arange(ng), (2 * P, ng))
    if layout.corrections:
        fcols = ng + 6 * np.repeat(layout.frame_index, 2)[:, None] + np.arange(6)
        idx = np.concatenate([idx, fcols], axis=1)
        indptr = np.concatenate([np.arange(2 * P + 1) * k,
                                 2 * P * k + np.arange(1, 6 * F + 1)])
        indices = np.concatenate([idx.ravel(), ng + np.arange(6 * F)])
        values = np.concatenate([data.ravel(), np.ones(6 * F)])
    else:
        indptr = np.arange(2 * P + 1) * k
        indices, values = idx.ravel(), data.ravel()
    pidx = layout.prior_index
    if pidx.size:
        indptr = np.concatenate([indptr, indptr[-1] + np.arange(1, pidx.size + 1)])
        indices = np.concatenate([indices, pidx])
        values = np.concatenate([values, 1.0 / layout.prior_sigma[pidx]])
    return sp.csr_matrix((values, indices, indptr), shape=(layout.n_residuals, layout.n_params))


def start_vector(layout: Layout, X: np.ndarray, Y: np.ndarray, s: float,
                 delta: np.ndarray | None = None) -> np.ndarray:
    """``theta`` from transforms X, Y (4, 4), square size ``s`` (m) and corrections (F, 6)."""
    parts = [X[:3, 3], Rotation.from_matrix(X[:3, :3]).as_rotvec(), Y[:3, 3],
             Rotation.from_matrix(Y[:3, :3]).as_rotvec(), [s / layout.s0]]
    if layout.refine_intrinsics:
        parts.append(intrinsics_params(layout.intrinsics))
    if layout.corrections:
        d = np.zeros((layout.n_frames, 6)) if delta is None else np.asarray(delta, float)
        parts.append((d / layout.robot_sigma.per_axis()).ravel())
    return np.concatenate([np.asarray(q, dtype=float).ravel() for q in parts])


def corner_errors_px(layout: Layout, theta: np.ndarray) -> np.ndarray:
    """(P,) pixel distance between model and detection of every corner."""
    r = evaluate(layout, theta)[:2 * layout.n_points].reshape(-1, 2) * layout.sigma_px
    return np.linalg.norm(r, axis=1)
