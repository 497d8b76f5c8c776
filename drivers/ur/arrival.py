"""When a UR move has arrived: the distance between two UR poses ``[x, y, z, rx, ry, rz]``
(m, rotation vector in rad), as position (m) and rotation (rad) errors."""

from __future__ import annotations

import numpy as np

from armcal.core.transforms import T_from_ur_pose, rotation_angle_between


def pose_error(actual6, target6) -> tuple[float, float]:
    """(position error m, rotation error rad) between two UR poses (6,)."""
    a, t = np.asarray(actual6, float), np.asarray(target6, float)
    position = float(np.linalg.norm(a[:3] - t[:3]))
    return position, rotation_angle_between(T_from_ur_pose(a), T_from_ur_pose(t))


def reached(actual6, target6, position_tol: float, orientation_tol: float) -> bool:
    """True when ``actual6`` is within the tolerances (m, rad) of ``target6``."""
    position, rotation = pose_error(actual6, target6)
    return position <= position_tol and rotation <= orientation_tol
