"""``armcal export``: a calibration in the format an integrator pastes (ROS 1/2, launch, URDF,
easy_handeye, easy_handeye2, MoveIt YAML, UR poses), on stdout or into a file. The frame-name
options are :mod:`armcal.capture.cli.options`' (``armcal solve`` has the same)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from armcal.capture.cli.options import (
    BASE_FRAME,
    BOARD_FRAME,
    CAMERA_FRAME,
    CAMERA_LINK_FRAME,
    FLANGE_FRAME,
    FRAMES_CONFIG,
    LINK_TO_OPTICAL,
    TCP_FRAME,
)
from armcal.capture.cli.terminal import handle_errors, say, warn


@handle_errors
def export_cmd(
    calibration: Path = typer.Argument(..., help="Calibration YAML written by armcal solve."),
    fmt: str = typer.Option(..., "--format", "-f", help="ros1, ros2, launch, urdf, "
                            "easy_handeye, easy_handeye2, moveit or ur."),
    out: Path = typer.Option(None, "-o", "--out", help="File to write (default: stdout)."),
    tcp_offset: str = typer.Option(None, "--tcp-offset", help="The TCP on the flange, "
                                   "x,y,z,rx,ry,rz (m, rad), when the file does not record it."),
    name: str = typer.Option("armcal", "--name", help="easy_handeye namespace prefix, "
                             "easy_handeye2 calibration name."),
    config: Path = FRAMES_CONFIG,
    base_frame: str = BASE_FRAME,
    flange_frame: str = FLANGE_FRAME,
    tcp_frame: str = TCP_FRAME,
    camera_link_frame: str = CAMERA_LINK_FRAME,
    camera_frame: str = CAMERA_FRAME,
    board_frame: str = BOARD_FRAME,
    link_to_optical: str = LINK_TO_OPTICAL,
) -> None:
    """Write a calibration for ROS 1/2, URDF, easy_handeye(2), MoveIt or the UR controller."""
    from armcal.capture.export import ExportInput, export
    from armcal.capture.workflows.exporting import export_source, write_export

    source = export_source(calibration, config, tcp_offset, base=base_frame,
                           flange=flange_frame, tcp=tcp_frame, camera_link=camera_link_frame,
                           camera_optical=camera_frame, board=board_frame,
                           link_to_optical=link_to_optical)
    data = ExportInput.of(source.calibration, source.frame_names, source.tcp_offset, name)
    text = export(data, fmt)
    for note in data.notes():
        warn(note)
    if out is None:
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    write_export(Path(out), text)
    say(f"wrote {out} ({fmt}: {data.published().parent} -> {data.published().child})")
