"""``armcal export``: a calibration file in the formats integrators paste (docs/design.md,
"Frames"): ROS 1 / ROS 2 ``static_transform_publisher`` command lines, a ROS 2 launch file, a
URDF/xacro joint, easy_handeye and easy_handeye2 calibration files (their loaders' layouts), a
YAML for MoveIt configurations (read with xacro's ``load_yaml``) and UR poses ``p[...]``.

Every format publishes the same transform first
(:meth:`~armcal.capture.export.common.ExportInput.published`): the camera in the robot base
(eye-to-hand) or on the tool flange (eye-in-hand; on the TCP when the TCP offset is unknown),
ending in the camera's link frame when its link-to-optical convention is named, else in its
optical frame; the other forms follow as comments.
"""

from __future__ import annotations

from armcal.capture.export.common import ExportInput
from armcal.capture.export.handeye import easy_handeye, easy_handeye2
from armcal.capture.export.ros import launch, moveit, ros1, ros2, urdf
from armcal.capture.export.ur import ur

#: format name -> (renderer, what it is)
FORMATS = {
    "ros1": (ros1, "ROS 1 tf2_ros static_transform_publisher command line"),
    "ros2": (ros2, "ROS 2 tf2_ros static_transform_publisher command line (flag form)"),
    "launch": (launch, "ROS 2 Python launch file with the static transform publisher"),
    "urdf": (urdf, "URDF / xacro fixed joint"),
    "easy_handeye": (easy_handeye, "easy_handeye (ROS 1) calibration YAML"),
    "easy_handeye2": (easy_handeye2, "easy_handeye2 (ROS 2) .calib YAML"),
    "moveit": (moveit, "YAML for a MoveIt configuration (xacro.load_yaml)"),
    "ur": (ur, "UR poses p[...] for the controller's installation"),
}


def export(data: ExportInput, fmt: str) -> str:
    """The text of ``data`` in format ``fmt`` (one of :data:`FORMATS`)."""
    from armcal.core.errors import InputError

    if fmt not in FORMATS:
        raise InputError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    return FORMATS[fmt][0](data)


__all__ = ["FORMATS", "ExportInput", "export"]
