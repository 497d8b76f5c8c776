"""``armcal check``: is the cell ready for capture? Reads only; nothing moves and no motion
command is sent.

Asks the arm's controller for its state first when it can (a blocking state is the reason),
connects to the arm and the camera it is given, reports the robot mode, safety state, TCP pose
and offset, the camera settings as read back, grabs one frame taken after now and looks for the
board, then verifies both links again. Returns the reasons the cell is not ready (empty: ready).
The devices are always closed.
"""

from __future__ import annotations

import math
import time

import numpy as np

from armcal.capture.store.cell_config import CellConfig
from armcal.capture.workflows.capture import close_devices
from armcal.capture.workflows.ui import UI
from armcal.core.errors import ArmcalError, DeviceError
from armcal.core.transforms import ur_pose_of
from armcal.drivers.protocols import (
    ROBOT_MODE_NAMES,
    SAFETY_MODE_NAMES,
    Arm,
    Camera,
    InspectableArm,
)
from armcal.solver import detect_board


def ur_text(pose6: np.ndarray) -> str:
    """A UR pose as the controller writes it: ``p[x, y, z, rx, ry, rz]`` (m, rad)."""
    return "p[" + ", ".join(f"{v:.5f}" for v in pose6) + "]"


def pose_text(pose6: np.ndarray) -> str:
    """A UR pose in mm and degrees, for people."""
    xyz = " ".join(f"{a} {v * 1000:.1f}" for a, v in zip("xyz", pose6[:3], strict=True))
    rot = " ".join(f"{a} {math.degrees(v):.2f}" for a, v in zip(("rx", "ry", "rz"), pose6[3:],
                                                                  strict=True))
    return f"{xyz} mm, rotation vector {rot} deg"


def check_arm(arm: Arm, cfg: CellConfig, ui: UI) -> list[str]:
    """Connect, report the arm's state and pose; return the reasons it is not ready.

    An :class:`~armcal.drivers.protocols.InspectableArm` (the UR adapter) is asked first, without
    opening a control link: a blocking state (e-stop, protective stop, power off, no remote
    control) is the reason and nothing is opened or uploaded."""
    if isinstance(arm, InspectableArm):
        try:
            report = arm.preflight()
        except DeviceError as exc:
            return [f"arm: {exc}"]
        ui.info(f"arm ({cfg.robot.driver}): controller says {report.words()}")
        blocking = report.blocking()
        if blocking is not None:
            return [f"arm: {blocking}"]
    try:
        arm.connect()
        state = arm.state()
    except DeviceError as exc:
        return [f"arm: {exc}"]
    robot = ROBOT_MODE_NAMES.get(state.robot_mode, "unknown")
    safety = SAFETY_MODE_NAMES.get(state.safety_mode, "unknown")
    ui.info(f"arm ({cfg.robot.driver}): robot mode {state.robot_mode} ({robot}), "
            f"safety mode {state.safety_mode} ({safety}), program "
            f"{'running' if state.program_running else 'not running'}")
    reasons = list(state.problems())
    try:
        sample = arm.read_pose()
    except DeviceError as exc:
        return [*reasons, f"arm: {exc}"]
    pose = ur_pose_of(sample.T_base_tcp)
    ui.info(f"TCP pose: {pose_text(pose)}")
    ui.info(f"          UR {ur_text(pose)}")
    offset = np.asarray(sample.tcp_offset, float)
    ui.info(f"TCP offset: {pose_text(offset)}  (UR {ur_text(offset)})")
    if not cfg.robot.limits.contains(sample.T_base_tcp):
        ui.warn("the TCP is outside the workspace box of robot.limits")
    return reasons


def recheck_arm(arm: Arm) -> list[str]:
    """After the rest of the check: is the arm's link still up and its data fresh, and (for an
    InspectableArm) does its controller still report no blocking state?"""
    try:
        if not arm.state().connected:
            return ["arm: the link was lost after the arm was checked"]
        arm.read_pose()  # fresh data, or LinkLostError
        if isinstance(arm, InspectableArm):
            blocking = arm.preflight().blocking()
            if blocking is not None:
                return [f"arm: after the arm was checked: {blocking}"]
    except DeviceError as exc:
        return [f"arm: the link was lost after the arm was checked: {exc}"]
    return []


def recheck_camera(camera: Camera, timeout_s: float) -> list[str]:
    """After the rest of the check: does the camera still deliver a frame taken after now?"""
    t_asked = time.monotonic()
    try:
        frame = camera.grab_after(t_asked, timeout_s=timeout_s)
    except DeviceError as exc:
        return [f"camera: lost after the camera was checked: {exc}"]
    if frame.timestamp <= t_asked:
        return ["camera: the last frame is stale"]
    return []


def check_camera(camera: Camera, cfg: CellConfig, timeout_s: float, ui: UI) -> list[str]:
    """Open the camera, report its settings, grab a frame after now and look for the board."""
    try:
        report = camera.open()
    except DeviceError as exc:
        return [f"camera: {exc}"]
    values = ", ".join(f"{k} {v}" for k, v in report.values.items())
    ui.info(f"camera ({cfg.camera.driver}): {values}")
    for message in report.warnings:
        ui.warn(f"camera: {message}")
    t_asked = time.monotonic()
    try:
        frame = camera.grab_after(t_asked, timeout_s=timeout_s)
    except DeviceError as exc:
        return [f"camera: {exc}"]
    reasons = []
    if frame.timestamp <= t_asked:
        reasons.append(f"camera: the frame is stale ({t_asked - frame.timestamp:.3f} s older "
                       "than asked)")
    height, width = frame.image.shape[:2]
    intr = cfg.intrinsics
    if intr is not None and (width, height) != (intr.width, intr.height):
        reasons.append(f"camera frames are {width}x{height} but the intrinsics are for "
                       f"{intr.width}x{intr.height}")
    det = detect_board(frame.image, cfg.board)
    if det.found:
        ui.info(f"frame {width}x{height}: board found, {len(det.ids)} of "
                f"{cfg.board.n_corners} corners ({det.method})")
    else:
        ui.info(f"frame {width}x{height}: board not found")
        reasons.append(f"the board is not in view ({det.reason or 'not detected'})")
    return reasons


def check_cell(cfg: CellConfig, arm: Arm, camera: Camera, ui: UI,
               timeout_s: float = 5.0) -> list[str]:
    """The whole check; returns the reasons the cell is not ready (empty: ready).

    Nothing moves and no motion command is sent: an InspectableArm is released (closed without
    a stop command), any other arm closed. When both parts passed, both links are verified
    again at the end, so a link lost during the check is not reported as ready."""
    intr = "known" if cfg.intrinsics is not None else "unknown (estimated from the images)"
    ui.info(f"cell {cfg.where}: {cfg.setup}, {cfg.board.type} "
            f"{cfg.board.inner_corners[0]}x{cfg.board.inner_corners[1]} inner corners, "
            f"square {cfg.board.square_size * 1000:g} mm, intrinsics {intr}")
    try:
        arm_reasons = check_arm(arm, cfg, ui)
        camera_reasons = check_camera(camera, cfg, timeout_s, ui)
        if not arm_reasons:
            arm_reasons = recheck_arm(arm)
        if not camera_reasons:
            camera_reasons = recheck_camera(camera, timeout_s)
    finally:
        if isinstance(arm, InspectableArm):
            release_devices(arm, camera, ui)
        else:
            close_devices(camera=camera, arm=arm, ui=ui)
    return arm_reasons + camera_reasons


def release_devices(arm: InspectableArm, camera: Camera, ui: UI) -> None:
    """Release the arm (no motion command) and close the camera; failures are warnings."""
    for what, end in (("arm", arm.release), ("camera", camera.close)):
        try:
            end()
        except ArmcalError as exc:
            ui.warn(f"closing the {what}: {exc}")
