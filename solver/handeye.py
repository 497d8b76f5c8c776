"""What a calibration says, in one type for both setups: :class:`HandEye`.

The solver returns one (inside :class:`~armcal.solver.fit.Fit`), the calibration
file stores and reads one, validation, the planner, the report and the simulated cell's truth all
predict with one. Setup-neutral names (:mod:`armcal.core.frames`): ``T_mount_camera`` is
``T_base_camera`` (eye-to-hand) or ``T_tcp_camera`` (eye-in-hand); ``T_mount_board`` is
``T_tcp_board`` or ``T_base_board``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from armcal.core.frames import Setup, T_camera_board, tool_pose
from armcal.solver.board import BoardSpec
from armcal.solver.camera_model import Intrinsics, project_board


@dataclass(frozen=True)
class HandEye:
    """A hand-eye calibration: the two transforms, the square size and the camera model.

    Attributes:
        setup: eye-to-hand or eye-in-hand.
        T_mount_camera: (4, 4) the camera in the frame it is fixed to (base or tcp), metres.
        T_mount_board: (4, 4) the board in the frame it is fixed to (tcp or base), metres.
        square_size: board square side, metres (as solved, or as given).
        intrinsics: the camera model the transforms go with.
    """

    setup: Setup
    T_mount_camera: np.ndarray
    T_mount_board: np.ndarray
    square_size: float
    intrinsics: Intrinsics

    def __post_init__(self):
        object.__setattr__(self, "setup", Setup(self.setup))
        object.__setattr__(self, "T_mount_camera", np.asarray(self.T_mount_camera, float))
        object.__setattr__(self, "T_mount_board", np.asarray(self.T_mount_board, float))
        object.__setattr__(self, "square_size", float(self.square_size))

    @classmethod
    def from_named(cls, setup: Setup, transforms: dict, square_size: float,
                   intrinsics: Intrinsics) -> HandEye:
        """Build from ``{"T_base_camera": ..., "T_tcp_board": ...}`` (the setup's names)."""
        setup = Setup(setup)
        return cls(setup, transforms[setup.camera_transform], transforms[setup.board_transform],
                   square_size, intrinsics)

    @property
    def transforms(self) -> dict[str, np.ndarray]:
        """The two transforms under their setup's names (camera side first)."""
        return {self.setup.camera_transform: self.T_mount_camera,
                self.setup.board_transform: self.T_mount_board}

    def with_(self, **changes) -> HandEye:
        """A copy with some fields replaced."""
        return replace(self, **changes)

    def T_camera_board(self, T_base_tcp: np.ndarray) -> np.ndarray:
        """Predicted (4, 4) board pose in the camera for a tool pose (4, 4), or a stack."""
        return T_camera_board(self.setup, self.T_mount_camera, T_base_tcp, self.T_mount_board)

    def tool_pose_for(self, T_camera_board: np.ndarray) -> np.ndarray:
        """The tool pose ``T_base_tcp`` (4, 4) that puts the board at ``T_camera_board``."""
        return tool_pose(self.setup, self.T_mount_camera, T_camera_board, self.T_mount_board)

    def predict_corners(self, board: BoardSpec, T_base_tcp: np.ndarray,
                        corner_ids: np.ndarray) -> np.ndarray:
        """(N, 2) predicted pixels of ``corner_ids`` (N,) of ``board`` for a tool pose."""
        pts = board.corner_points(self.square_size)[np.asarray(corner_ids, dtype=np.int64)]
        return project_board(self.T_camera_board(T_base_tcp), pts, self.intrinsics)
