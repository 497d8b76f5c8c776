"""Where each unknown sits in the solver's parameter vector ``theta`` (after mrcal's
``mrcal_state_index_*``): named slices instead of bare numbers.

``theta`` (float64) is laid out as::

    [ camera (6) | board (6) | scale (1) | intrinsics (n_intrinsics) | corrections (6 F) ]

- ``camera``: ``[t (m), rotation vector (rad)]`` of the camera-side transform X
  (``T_base_camera`` eye-to-hand, ``T_tcp_camera`` eye-in-hand).
- ``board``: the same of the board-side transform Y (``T_tcp_board`` / ``T_base_board``).
- ``scale``: square size / nominal square size (dimensionless, about 1).
- ``intrinsics`` (only when refined): ``fx/fx0, fy/fy0, cx/fx0, cy/fy0, dist...``.
- ``corrections`` (only with the robot pose noise model): per-frame tool pose corrections
  ``delta'`` in units of their prior sigma, six per frame (``rho`` then ``phi``).

The first ``n_global`` entries are the global parameters; the result's ``parameters`` and
``covariance`` (:class:`armcal.solver.fit.Fit`) use the same positions (in
physical units: the square size in m, intrinsics in px), so the class attributes index them too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from armcal.core.frames import Setup

#: The two transforms and the scale: the globals that every layout has.
N_TRANSFORMS_AND_SCALE = 13
#: Parameters of one frame's robot pose correction (``rho`` (3), ``phi`` (3)).
N_CORRECTION = 6
#: Position of k3 among the intrinsics: fx fy cx cy k1 k2 p1 p2 k3.
K3_OFFSET = 8

TRANSFORM_AXES = ("tx", "ty", "tz", "rx", "ry", "rz")
INTRINSICS_NAMES = ("fx", "fy", "cx", "cy")
DIST_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x",
              "tau_y")


@dataclass(frozen=True)
class StateIndex:
    """Named positions in ``theta`` for a layout with ``n_intrinsics`` refined intrinsics and
    ``n_frames`` pose corrections (0 for either: not parameters).

    The class attributes (``camera``, ``camera_translation``, ``camera_rotation``, ``board``,
    ``board_translation``, ``board_rotation``, ``transforms``, ``scale``,
    ``transforms_and_scale``) do not depend on the layout."""

    n_intrinsics: int = 0
    n_frames: int = 0

    camera: ClassVar[slice] = slice(0, 6)
    camera_translation: ClassVar[slice] = slice(0, 3)
    camera_rotation: ClassVar[slice] = slice(3, 6)
    board: ClassVar[slice] = slice(6, 12)
    board_translation: ClassVar[slice] = slice(6, 9)
    board_rotation: ClassVar[slice] = slice(9, 12)
    transforms: ClassVar[slice] = slice(0, 12)
    scale: ClassVar[int] = 12
    transforms_and_scale: ClassVar[slice] = slice(0, N_TRANSFORMS_AND_SCALE)

    @property
    def n_global(self) -> int:
        """Transforms, scale and intrinsics: the parameters that every frame sees."""
        return N_TRANSFORMS_AND_SCALE + self.n_intrinsics

    @property
    def n_params(self) -> int:
        return self.n_global + N_CORRECTION * self.n_frames

    @property
    def globals(self) -> slice:
        return slice(0, self.n_global)

    @property
    def intrinsics(self) -> slice:
        return slice(N_TRANSFORMS_AND_SCALE, self.n_global)

    @property
    def k3(self) -> int | None:
        """Position of the third radial coefficient (None when it is not a parameter)."""
        return N_TRANSFORMS_AND_SCALE + K3_OFFSET if self.n_intrinsics > K3_OFFSET else None

    @property
    def corrections(self) -> slice:
        """All frames' corrections (``theta[corrections].reshape(F, 6)``)."""
        return slice(self.n_global, self.n_params)

    def correction(self, frame: int) -> slice:
        """The six corrections of frame number ``frame`` (0-based, layout order)."""
        start = self.n_global + N_CORRECTION * frame
        return slice(start, start + N_CORRECTION)

    def names(self, setup: Setup | str) -> tuple[str, ...]:
        """Names of the ``n_global`` global parameters for ``setup``: camera side, then board
        side (translation m, rotation vector rad), the square size (m): ``T_base_camera.tx`` ...
        ``square_size``; then, when refined, ``fx fy cx cy`` (px) and the distortion
        coefficients (``k1 k2 p1 p2 k3 ...``)."""
        x_name, y_name = Setup(setup).transform_names
        out = (tuple(f"{x_name}.{a}" for a in TRANSFORM_AXES)
               + tuple(f"{y_name}.{a}" for a in TRANSFORM_AXES) + ("square_size",))
        if self.n_intrinsics:
            out += INTRINSICS_NAMES + DIST_NAMES[:self.n_intrinsics - len(INTRINSICS_NAMES)]
        return out
