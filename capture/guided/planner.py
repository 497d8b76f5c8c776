"""Pose planning: robot poses that show the whole board, spread over the image, depths and tilts.

Planning happens in the camera frame, where "in view" is easy to state, and is mapped to robot
poses with the current estimate of the cell (a :class:`~armcal.solver.handeye.HandEye`,
:meth:`~armcal.solver.handeye.HandEye.tool_pose_for`).

Each candidate: choose where the board centre appears (a cell of a grid over the image), at what
depth (a range around the start distance), and how the board is turned: the start orientation
tilted by up to ``max_tilt_deg`` about an axis perpendicular to the line of sight, and rolled about
it. A candidate is kept when every corner is predicted inside the image with a margin, the TCP lies
in the workspace box, and the arm says the target is allowed (``is_allowed``). The kept poses are
ordered by a nearest-neighbour tour from the start pose to keep motions short.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from armcal.capture.store.plan_config import PlanPoseSettings
from armcal.core.config import parse
from armcal.core.errors import DegenerateDataError, InputError
from armcal.core.transforms import make_T, rotation_angle_between
from armcal.drivers.settings import MotionLimits
from armcal.solver import BoardSpec, HandEye, Intrinsics, project_board


@dataclass(frozen=True)
class PlanSettings:
    """How to plan. Angles in degrees, distances as fractions or metres as named.

    Validated where it is read (:meth:`from_dict`, and the cell config's ``plan:`` section) by
    :class:`~armcal.capture.store.plan_config.PlanPoseSettings`, whose fields these are."""

    n_poses: int = 20
    max_tilt_deg: float = 35.0
    max_roll_deg: float = 30.0
    depth_range: tuple[float, float] = (0.85, 1.2)  # times the start distance camera-board
    grid: tuple[int, int] = (3, 3)                  # image cells (columns, rows) to spread over
    margin_px: float = 30.0
    n_candidates: int = 400
    seed: int = 0

    @staticmethod
    def from_dict(data: dict | None, where: str) -> PlanSettings:
        """Settings from a mapping (a saved plan's ``settings``); InputError names ``where`` and
        the key."""
        return PlanSettings(**parse(PlanPoseSettings, data or {}, where).model_dump())


@dataclass(frozen=True)
class PlannedPose:
    """One pose of a plan: index (0-based), target ``T_base_tcp`` (4, 4), predicted view."""

    index: int
    T_base_tcp: np.ndarray
    image_cell: tuple[int, int] = (0, 0)
    depth_m: float = 0.0
    tilt_deg: float = 0.0

    def to_dict(self) -> dict:
        return {"index": self.index, "T_base_tcp": np.asarray(self.T_base_tcp).tolist(),
                "image_cell": list(self.image_cell), "depth_m": float(self.depth_m),
                "tilt_deg": float(self.tilt_deg)}

    @staticmethod
    def from_dict(data: dict, where: str) -> PlannedPose:
        from armcal.core.transforms import check_rigid

        try:
            return PlannedPose(int(data["index"]),
                               check_rigid(np.asarray(data["T_base_tcp"], float), where),
                               tuple(data.get("image_cell", (0, 0))),
                               float(data.get("depth_m", 0.0)), float(data.get("tilt_deg", 0.0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{where}: malformed planned pose ({exc})") from None


@dataclass(frozen=True)
class Plan:
    """A plan is data: poses in execution order, and the settings that made it."""

    poses: tuple[PlannedPose, ...]
    settings: PlanSettings = field(default_factory=PlanSettings)
    start_T_base_tcp: np.ndarray | None = None

    def to_dict(self) -> dict:
        return {"settings": {k: list(v) if isinstance(v, tuple) else v
                             for k, v in self.settings.__dict__.items()},
                "start_T_base_tcp": None if self.start_T_base_tcp is None
                else np.asarray(self.start_T_base_tcp).tolist(),
                "poses": [p.to_dict() for p in self.poses]}

    @staticmethod
    def from_dict(data: dict, where: str) -> Plan:
        if not isinstance(data, dict) or not isinstance(data.get("poses"), list):
            raise InputError(f"{where}: not a plan (expected a mapping with a 'poses' list)")
        settings = PlanSettings.from_dict(data.get("settings"), f"{where}: settings")
        poses = tuple(PlannedPose.from_dict(p, f"{where}: pose {k}")
                      for k, p in enumerate(data["poses"]))
        start = data.get("start_T_base_tcp")
        return Plan(poses, settings, None if start is None else np.asarray(start, float))


def board_in_view(T_camera_board: np.ndarray, board: BoardSpec, intrinsics: Intrinsics,
                  square_size: float, margin_px: float) -> bool:
    """True when every board corner projects inside the image, ``margin_px`` from its edges."""
    if T_camera_board[2, 3] <= 0:
        return False
    px = project_board(T_camera_board, board.corner_points(square_size), intrinsics)
    if not np.all(np.isfinite(px)):
        return False
    normal_z = T_camera_board[2, 2]  # board z axis in camera; > 0: printed side faces camera
    if normal_z < 0.2:
        return False
    return bool(np.all(px[:, 0] >= margin_px) and np.all(px[:, 0] <= intrinsics.width - margin_px)
                and np.all(px[:, 1] >= margin_px)
                and np.all(px[:, 1] <= intrinsics.height - margin_px))


def _candidate(est: HandEye, board: BoardSpec, T_cb_start: np.ndarray, settings: PlanSettings,
               rng: np.random.Generator, cell: tuple[int, int]) -> tuple[np.ndarray, float, float]:
    """One candidate ``T_camera_board`` with its board centre in image ``cell``."""
    K = est.intrinsics.K
    cols, rows = settings.grid
    u = (cell[0] + rng.uniform(0.2, 0.8)) / cols * est.intrinsics.width
    v = (cell[1] + rng.uniform(0.2, 0.8)) / rows * est.intrinsics.height
    depth = float(np.linalg.norm(T_cb_start[:3, 3])) * rng.uniform(*settings.depth_range)
    ray = np.linalg.solve(K, [u, v, 1.0])
    ray /= np.linalg.norm(ray)
    tilt = np.radians(settings.max_tilt_deg) * np.sqrt(rng.uniform(0.05, 1.0))
    phi = rng.uniform(0, 2 * np.pi)
    axis = np.array([np.cos(phi), np.sin(phi), 0.0])  # perpendicular to the optical axis
    roll = np.radians(rng.uniform(-settings.max_roll_deg, settings.max_roll_deg))
    R = (Rotation.from_rotvec(axis * tilt) * Rotation.from_rotvec([0, 0, roll])).as_matrix()
    R_cb = R @ T_cb_start[:3, :3]
    half = 0.5 * est.square_size * (np.array(board.inner_corners) - 1)
    centre_board = np.array([half[0], half[1], 0.0])
    t = ray * depth - R_cb @ centre_board
    return make_T(R_cb, t), depth, float(np.degrees(tilt))


def plan_poses(est: HandEye, board: BoardSpec, start_T_base_tcp: np.ndarray,
               limits: MotionLimits, settings: PlanSettings,
               is_allowed: Callable[[np.ndarray], str | None] | None = None) -> Plan:
    """A plan of ``settings.n_poses`` poses (see the module docstring).

    ``is_allowed(T_base_tcp)`` returns None when the arm can reach the target, else a reason.
    Raises DegenerateDataError when too few candidates are in view and reachable.
    """
    rng = np.random.default_rng(settings.seed)
    T_cb_start = est.T_camera_board(start_T_base_tcp)
    if T_cb_start[2, 3] <= 0:
        raise DegenerateDataError("planning: the board is predicted behind the camera at the "
                                  "start pose; check the start pose and the cell estimate")
    cells = [(i, j) for j in range(settings.grid[1]) for i in range(settings.grid[0])]
    accepted: list[PlannedPose] = []
    rejected = {"out of view": 0, "outside workspace": 0, "not allowed": 0}
    for k in range(settings.n_candidates):
        if len(accepted) >= settings.n_poses:
            break
        cell = cells[k % len(cells)]
        T_cb, depth, tilt = _candidate(est, board, T_cb_start, settings, rng, cell)
        if not board_in_view(T_cb, board, est.intrinsics, est.square_size, settings.margin_px):
            rejected["out of view"] += 1
            continue
        T_btcp = est.tool_pose_for(T_cb)
        if not limits.contains(T_btcp):
            rejected["outside workspace"] += 1
            continue
        if is_allowed is not None and is_allowed(T_btcp) is not None:
            rejected["not allowed"] += 1
            continue
        accepted.append(PlannedPose(len(accepted), T_btcp, cell, depth, tilt))
    if len(accepted) < min(settings.n_poses, 3):
        why = ", ".join(f"{v} {k}" for k, v in rejected.items() if v)
        raise DegenerateDataError(f"planning: only {len(accepted)} of {settings.n_poses} poses "
                                  f"keep the board in view and are reachable ({why}); widen the "
                                  "workspace box, lower max_tilt_deg or move the start pose")
    ordered = order_poses(accepted, start_T_base_tcp)
    return Plan(tuple(ordered), settings, np.asarray(start_T_base_tcp, float))


def motion_cost(T_a: np.ndarray, T_b: np.ndarray, metres_per_radian: float = 0.3) -> float:
    """A distance between two TCP poses: metres plus ``metres_per_radian`` per radian turned."""
    return float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])
                 + metres_per_radian * rotation_angle_between(T_a, T_b))


def order_poses(poses: list[PlannedPose], start: np.ndarray) -> list[PlannedPose]:
    """Nearest-neighbour tour from ``start``; indices renumbered in execution order."""
    remaining = list(poses)
    current = np.asarray(start, float)
    ordered = []
    while remaining:
        k = min(range(len(remaining)),
                key=lambda i: motion_cost(current, remaining[i].T_base_tcp))
        pose = remaining.pop(k)
        ordered.append(PlannedPose(len(ordered), pose.T_base_tcp, pose.image_cell, pose.depth_m,
                                   pose.tilt_deg))
        current = pose.T_base_tcp
    return ordered
