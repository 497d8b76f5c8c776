"""The frame-name options of ``armcal solve`` and ``armcal export``, declared once.

Each is a typer option with its help; both commands pass what was given to
:func:`armcal.capture.workflows.frame_names.frame_names_from` (None keeps the name before).
"""

from __future__ import annotations

import typer

BASE_FRAME = typer.Option(None, "--base-frame", help="Robot base frame id (default 'base', "
                          "the controller's base; ur_robot_driver's 'base').")
FLANGE_FRAME = typer.Option(None, "--flange-frame", help="Tool flange frame id (default "
                            "'tool0').")
TCP_FRAME = typer.Option(None, "--tcp-frame", help="TCP frame id, the pose the controller "
                         "reports (default 'tool0_controller').")
CAMERA_LINK_FRAME = typer.Option(None, "--camera-link-frame", help="Camera link frame id "
                                 "(default 'camera_link').")
CAMERA_FRAME = typer.Option(None, "--camera-frame", help="Camera optical frame id, the frame "
                            "armcal solves for (default 'camera_optical_frame').")
BOARD_FRAME = typer.Option(None, "--board-frame", help="Board frame id (default "
                           "'calibration_board').")
LINK_TO_OPTICAL = typer.Option(
    None, "--link-to-optical", help="The camera driver's link-to-optical transform: 'rep103' "
    "(ROS optical frame, REP 103), 'none', or 'x y z roll pitch yaw' (m, rad), e.g. from "
    "tf2_echo camera_link camera_color_optical_frame. Given: the link frame is published.")
FRAMES_CONFIG = typer.Option(None, "--config", help="Cell config whose frame_names apply.")
