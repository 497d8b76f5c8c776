"""The calibration problem as a plain struct, and the options of a solve.

Frames and units (docs/design.md, "Conventions"): metres, radians, pixels. ``T_a_b`` maps
points of frame b into frame a (``p_a = T_a_b @ p_b``).

Model (docs/method.md, "Model"). Eye-to-hand (static camera, board on the tool)::

    pixel = project(K, dist, inv(T_base_camera) @ T_base_tcp @ T_tcp_board @ (s * grid))

Eye-in-hand (camera on the tool, board fixed in the cell)::

    pixel = project(K, dist, inv(T_tcp_camera) @ inv(T_base_tcp) @ T_base_board @ (s * grid))

The solver writes both as ``T_camera_board = inv(X) @ A @ Y`` with ``X`` the camera-side unknown
(``T_base_camera`` / ``T_tcp_camera``), ``Y`` the board-side unknown (``T_tcp_board`` /
``T_base_board``) and ``A`` the (corrected) robot pose, ``T_base_tcp`` or its inverse.

Robot pose noise: the reported tool pose is a measurement. The true pose is
``T_base_tcp_true = T_base_tcp_reported @ E(delta)`` with ``E(delta) = make_T(Exp(phi), rho)``,
``delta = (rho, phi)`` expressed in the reported tcp frame (metres, radians).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from armcal.core.errors import InputError
from armcal.core.frames import Setup
from armcal.core.transforms import check_rigid
from armcal.solver.board import BoardSpec
from armcal.solver.camera_model import Intrinsics
from armcal.solver.priors import DEFAULT_ROBOT_MODEL, IntrinsicsPrior, robot_preset
from armcal.solver.robot_sigma import RobotSigma
from armcal.solver.state_index import StateIndex

Cost = Literal["robust", "trimmed", "plain"]


def parameter_names(setup: Setup) -> tuple[str, ...]:
    """The 13 parameter names for ``setup``: camera side, then board side (translation m,
    rotation vector rad), then the square size (m): ``T_base_camera.tx`` ... ``square_size``
    (:meth:`armcal.solver.state_index.StateIndex.names`)."""
    return StateIndex().names(setup)


@dataclass(frozen=True)
class Observation:
    """One frame.

    Attributes:
        frame_id: a name for the frame (image file name or index), used in every report.
        T_base_tcp: (4, 4) reported tool pose in the base frame, metres.
        corner_ids: (N,) int64 ids into ``board.corner_points()``.
        corners_px: (N, 2) float64 detected pixel positions (OpenCV pixel convention).
    """

    frame_id: str
    T_base_tcp: np.ndarray
    corner_ids: np.ndarray
    corners_px: np.ndarray

    def __post_init__(self):
        T = check_rigid(self.T_base_tcp, f"frame {self.frame_id}: T_base_tcp")
        ids = np.asarray(self.corner_ids).reshape(-1).astype(np.int64)
        px = np.asarray(self.corners_px, dtype=float).reshape(-1, 2)
        if ids.size != px.shape[0]:
            raise InputError(f"frame {self.frame_id}: {ids.size} corner ids but {px.shape[0]} "
                             "pixel positions")
        if not np.all(np.isfinite(px)):
            raise InputError(f"frame {self.frame_id}: corner pixels contain NaN or infinity")
        if ids.size != np.unique(ids).size:
            raise InputError(f"frame {self.frame_id}: duplicate corner ids")
        object.__setattr__(self, "T_base_tcp", T)
        object.__setattr__(self, "corner_ids", ids)
        object.__setattr__(self, "corners_px", px)


@dataclass(frozen=True)
class CalibrationProblem:
    """Everything the solver needs. ``board.square_size`` is the user's nominal size."""

    setup: Setup
    board: BoardSpec
    intrinsics: Intrinsics
    observations: tuple[Observation, ...]

    def __post_init__(self):
        object.__setattr__(self, "setup", Setup.parse(self.setup))
        obs = tuple(self.observations)
        n = self.board.n_corners
        for o in obs:
            if o.corner_ids.size and (o.corner_ids.min() < 0 or o.corner_ids.max() >= n):
                raise InputError(f"frame {o.frame_id}: corner id out of range 0..{n - 1}")
        ids = [o.frame_id for o in obs]
        if len(set(ids)) != len(ids):
            raise InputError("observations: frame ids are not unique")
        object.__setattr__(self, "observations", obs)

    @property
    def frame_ids(self) -> tuple[str, ...]:
        return tuple(o.frame_id for o in self.observations)

    def subset(self, indices) -> CalibrationProblem:
        """The problem restricted to observations ``indices`` (repeats allowed; repeated frames
        get ``#k`` suffixes so that ids stay unique)."""
        seen: dict[str, int] = {}
        obs = []
        for i in indices:
            o = self.observations[int(i)]
            k = seen.get(o.frame_id, 0)
            seen[o.frame_id] = k + 1
            fid = o.frame_id if k == 0 else f"{o.frame_id}#{k}"
            obs.append(Observation(fid, o.T_base_tcp, o.corner_ids, o.corners_px))
        return CalibrationProblem(self.setup, self.board, self.intrinsics, tuple(obs))


@dataclass(frozen=True)
class SolveOptions:
    """Options of :func:`armcal.solver.refine.solve`. Every field is echoed in the result.

    Attributes:
        cost: ``"robust"`` (default: robust loss on corners, per-frame robot pose corrections
            under a prior, outlier rejection), ``"trimmed"`` (the method's trimmed RMS, robot
            poses exact) or ``"plain"`` (least squares, robot poses exact, no rejection).
        fix_square_size: keep ``board.square_size`` instead of solving it.
        square_size_tolerance: relative one-sigma prior on the square size around the board's
            nominal value; None: the board file's ``square_size_tolerance``, else
            :data:`~armcal.solver.priors.DEFAULT_SQUARE_TOLERANCE` (1 %).
        refine_intrinsics: also refine fx, fy, cx, cy and the distortion coefficients.
        intrinsics_prior: with ``refine_intrinsics``, a Gaussian prior centred on the given
            intrinsics (factory values); None: no prior (intrinsics estimated from the same
            frames).
        refine_k3: with ``refine_intrinsics``, free k3 too (default: held, as the intrinsics
            estimate holds it: with tens of views of a board that covers part of the image a
            free k3 fits noise and extrapolates badly towards the corners).
        robot_model: arm preset of :data:`~armcal.solver.priors.ROBOT_PRESETS` (its absolute
            accuracy is the starting robot pose sigma).
        robot_sigma_translation_m, robot_sigma_rotation_rad: starting robot pose sigmas per
            axis (robust cost only); None: the preset's.
        estimate_robot_sigma: estimate both robot sigmas from the data (variance components,
            robust before outlier rejection, then on the kept frames); off: the given sigmas are
            taken as known.
        corner_sigma_px: corner noise per coordinate; None estimates it from the per-frame PnP
            residuals (independent of the robot), which weights corners against robot poses.
        loss, loss_scale: scipy loss on the corner residuals and its scale in corner sigmas.
        frame_outlier_threshold: a frame is dropped when its normalised RMS residual (in corner
            sigmas, including its pose prior) exceeds this and is far beyond the other frames.
        point_outlier_threshold: a corner is dropped when its residual exceeds this many sigmas.
        max_rejected_fraction: never drop more than this fraction of the frames.
        max_rejected_corner_fraction: never drop more than this fraction of all corners.
        max_rejected_corners_per_frame: never drop more than this fraction of one frame's
            corners: a frame with more large residuals disagrees as a whole (its pose), which
            dropping corners would hide.
        trim_fraction: share of the worst corners the trimmed cost discards (the method: 0.2).
        max_nfev: iteration cap per least-squares run.
    """

    cost: Cost = "robust"
    fix_square_size: bool = False
    square_size_tolerance: float | None = None
    refine_intrinsics: bool = False
    intrinsics_prior: IntrinsicsPrior | None = None
    refine_k3: bool = False
    robot_model: str = DEFAULT_ROBOT_MODEL
    robot_sigma_translation_m: float | None = None
    robot_sigma_rotation_rad: float | None = None
    estimate_robot_sigma: bool = True
    corner_sigma_px: float | None = None
    loss: str = "huber"
    loss_scale: float = 3.0
    frame_outlier_threshold: float = 3.0
    point_outlier_threshold: float = 6.0
    max_rejected_fraction: float = 0.34
    max_rejected_corner_fraction: float = 0.05
    max_rejected_corners_per_frame: float = 0.1
    trim_fraction: float = 0.2
    max_nfev: int = 100

    def __post_init__(self):
        if self.cost not in ("robust", "trimmed", "plain"):
            raise InputError(f"cost must be 'robust', 'trimmed' or 'plain', got {self.cost!r}")
        preset = robot_preset(self.robot_model)
        if self.robot_sigma_translation_m is None:
            object.__setattr__(self, "robot_sigma_translation_m", preset.translation_m)
        if self.robot_sigma_rotation_rad is None:
            object.__setattr__(self, "robot_sigma_rotation_rad", preset.rotation_rad)
        if not (self.robot_sigma_translation_m > 0 and self.robot_sigma_rotation_rad > 0):
            raise InputError("robot pose sigmas must be positive")
        if self.corner_sigma_px is not None and self.corner_sigma_px <= 0:
            raise InputError(f"corner_sigma_px must be positive, got {self.corner_sigma_px}")
        if not 0.0 <= self.trim_fraction < 0.9:
            raise InputError(f"trim_fraction must be in [0, 0.9), got {self.trim_fraction}")
        if self.square_size_tolerance is not None and not self.square_size_tolerance > 0:
            raise InputError("square_size_tolerance must be a positive fraction (0.01 = 1 %), "
                             f"got {self.square_size_tolerance}")

    @property
    def robot_sigma(self) -> RobotSigma:
        """The starting robot pose sigmas (``robot_sigma_translation_m``, ``..._rotation_rad``)."""
        return RobotSigma(self.robot_sigma_translation_m, self.robot_sigma_rotation_rad)

    def to_dict(self) -> dict:
        """Plain-Python mapping of the options (YAML-ready)."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        if self.intrinsics_prior is not None:
            out["intrinsics_prior"] = dict(vars(self.intrinsics_prior))
        return out
