"""Capture use cases at the cell: the guided session, a live validation capture, a dry-run plan,
and guiding the arm to a start pose in freedrive.

The caller (the CLI) opens the devices (it is the only place that chooses real or simulated
drivers) and supplies ``confirm_plan(plan, phase) -> bool``, which shows the plan and asks;
nothing moves unless it says yes. Every function here closes the devices it was given, whatever
happens (Ctrl-C included: the engine stops the arm and closes the session first).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armcal.capture.guided.engine import (
    CaptureEngine,
    CaptureOutcome,
    PlanDeclined,
    SessionAborted,
)
from armcal.capture.guided.planner import Plan, plan_poses
from armcal.capture.guided.session import GuidedSession, GuidedSettings, exploration_poses
from armcal.capture.store.calibration_file import load_calibration
from armcal.capture.store.cell_config import CellConfig
from armcal.capture.store.session import SessionHeader, SessionWriter
from armcal.capture.workflows.settings import guided_settings
from armcal.capture.workflows.ui import UI
from armcal.core.errors import ArmcalError, InputError
from armcal.drivers.protocols import Arm, Camera
from armcal.solver import board_pose, detect_board

ConfirmPlan = Callable[[Plan, str], bool]


def session_header(cfg: CellConfig) -> SessionHeader:
    """The header of a session captured on the cell ``cfg``."""
    return SessionHeader(setup=cfg.setup, board=cfg.board, source=f"capture ({cfg.robot.driver})",
                         camera=cfg.camera.raw, robot=cfg.robot.raw,
                         extra={"cell_config": str(cfg.path) if cfg.path else None})


def close_devices(arm: Arm, camera: Camera, ui: UI) -> None:
    """Close both devices; a failure to close is a warning, never a lost session."""
    for device in (arm, camera):
        try:
            device.close()
        except ArmcalError as exc:
            ui.warn(f"closing {type(device).__name__}: {exc}")


def live_status(det, board, intrinsics, image_shape) -> str:
    """One line of live feedback: found, corners, where in the image, how big, how far."""
    if not det.found:
        return f"board not found: {det.reason}"
    height, width = image_shape[:2]
    centre = det.corners_px.mean(axis=0)
    span = det.corners_px.max(axis=0) - det.corners_px.min(axis=0)
    where = ("left" if centre[0] < width / 3 else "right" if centre[0] > 2 * width / 3
             else "centre")
    where = ("top " if centre[1] < height / 3 else "bottom " if centre[1] > 2 * height / 3
             else "") + where
    text = (f"board found: {len(det.ids)} of {board.n_corners} corners, {where} of the image "
            f"(centre {centre[0]:.0f}, {centre[1]:.0f} px), spanning {100 * span[0] / width:.0f}"
            f" % x {100 * span[1] / height:.0f} % of it")
    if intrinsics is not None:
        try:
            T_camera_board, _, _ = board_pose(board.corner_points()[det.ids], det.corners_px,
                                              intrinsics)
            text += f", {np.linalg.norm(T_camera_board[:3, 3]):.2f} m from the camera"
        except (ValueError, ArithmeticError):
            pass
    return text


def guide_to_start(arm: Arm, camera: Camera, cfg: CellConfig, ui: UI,
                   user_is_done: Callable[[], bool]) -> np.ndarray:
    """Freedrive with live board feedback until ``user_is_done()`` while the board is in
    view; returns the tool pose then (4, 4). Freedrive is always switched off again."""
    arm.set_freedrive(True)
    ui.info("Freedrive is on: guide the board into view, then press Enter.")
    try:
        while True:
            frame = camera.grab_after(time.monotonic(), timeout_s=2.0)
            det = detect_board(frame.image, cfg.board)
            ui.info(live_status(det, cfg.board, cfg.intrinsics, frame.image.shape))
            if user_is_done():
                if det.found:
                    break
                ui.info("the board is not in view yet; keep guiding")
    finally:
        arm.set_freedrive(False)
    return arm.read_pose().T_base_tcp


@dataclass(frozen=True)
class CaptureRun:
    """What a guided capture left: the session writer (its frames), the outcome, the session."""

    writer: SessionWriter
    outcome: CaptureOutcome
    session: GuidedSession


def run_capture(cfg: CellConfig, out: Path, *, arm: Arm, camera: Camera, ui: UI,
                confirm_plan: ConfirmPlan, resume: bool = False,
                user_is_done: Callable[[], bool] | None = None) -> CaptureRun:
    """The guided session into ``out`` (new, or continued with ``resume``).

    Without ``robot.start_pose`` the user guides the arm in freedrive (``user_is_done`` says
    when; without it that is an error). A declined plan leaves no new session folder behind.
    Raises KeyboardInterrupt after the arm was stopped and the session closed."""
    writer = SessionWriter.resume(out) if resume else SessionWriter.create(
        out, session_header(cfg), cfg.intrinsics)
    if resume:
        ui.info(f"resuming {out}: {len(writer.frames)} frames stored, "
                f"{len(writer.session.skips)} poses skipped so far")
    settings = guided_settings(cfg)
    try:
        arm.connect()
        report = camera.open()
        for message in report.warnings:
            ui.warn(f"camera: {message}")
        start = cfg.robot.start_pose
        if start is None:
            if user_is_done is None:
                raise InputError(f"{cfg.where}: robot.start_pose is not set and there is no "
                                 "terminal to guide the arm by hand; set robot.start_pose")
            start = guide_to_start(arm, camera, cfg, ui, user_is_done)
        size = (int(report.values.get("width", 0)), int(report.values.get("height", 0)))
        session = GuidedSession(arm, camera, writer, ui, cfg.setup, cfg.board, cfg.intrinsics,
                                size, settings)

        def confirm_paused(plan: Plan, phase: str) -> bool:
            with ui.paused():
                return confirm_plan(plan, phase)

        try:
            outcome = session.run(start, confirm_paused)
        except KeyboardInterrupt:
            ui.warn(f"interrupted: the arm was stopped and {out} closed with "
                    f"{len(writer.frames)} frames; continue with: armcal capture "
                    f"--config {cfg.path} --out {out} --resume")
            raise
        except SessionAborted:  # a device did not come back within its budget
            ui.warn(f"{out} closed with {len(writer.frames)} frames; once the device is back, "
                    f"continue with: armcal capture --config {cfg.path} --out {out} --resume")
            raise
        except PlanDeclined:
            if not resume:
                _remove_if_untouched(Path(out))
            raise
    finally:
        close_devices(arm, camera, ui)
    return CaptureRun(writer, outcome, session)


def _remove_if_untouched(folder: Path) -> None:
    """Remove a session folder that holds only what creating it wrote (no frame, no record)."""
    created = {"session.yaml", "intrinsics.yaml", "frames"}
    names = {p.name for p in folder.iterdir()}
    if names <= created and not any((folder / "frames").iterdir()):
        shutil.rmtree(folder)


def validation_plan(cfg: CellConfig, calibration_path: Path, n_poses: int, *,
                    arm: Arm | None = None, seed: int = 101) -> Plan:
    """Fresh poses planned with a calibration (checked with ``arm.check_reachable`` when an
    arm is given), for a live validation capture."""
    cal = load_calibration(calibration_path)
    settings = guided_settings(cfg)
    start = cfg.robot.start_pose
    if start is None:
        raise InputError(f"{cfg.where}: robot.start_pose is needed to plan validation poses")
    plan_settings = type(settings.plan)(n_poses=n_poses, seed=seed,
                                        max_tilt_deg=settings.plan.max_tilt_deg,
                                        depth_range=settings.plan.depth_range)
    return plan_poses(cal.hand_eye, cfg.board, start, cfg.robot.limits, plan_settings,
                      is_allowed=None if arm is None else arm.check_reachable)


def capture_validation_poses(cfg: CellConfig, calibration_path: Path, out: Path,
                             n_poses: int, *, arm: Arm, camera: Camera, ui: UI,
                             confirm_plan: ConfirmPlan, seed: int = 101) -> SessionWriter:
    """Capture ``n_poses`` fresh poses, planned with the calibration, into a new session."""
    cal = load_calibration(calibration_path)
    plan = validation_plan(cfg, calibration_path, n_poses, arm=arm, seed=seed)
    if not confirm_plan(plan, "validation"):
        raise PlanDeclined("the validation plan was not confirmed; nothing moved")
    writer = SessionWriter.create(out, session_header(cfg), cal.hand_eye.intrinsics)
    try:
        arm.connect()
        camera.open()
        engine = CaptureEngine(arm, camera, writer, lambda img: detect_board(img, cfg.board),
                               ui, guided_settings(cfg).capture)
        engine.run(plan)
    finally:
        close_devices(arm, camera, ui)
    return writer


def dry_run_plan(cfg: CellConfig, calibration_path: Path | None = None,
                 n_poses: int | None = None) -> tuple[Plan, str]:
    """``armcal plan``: the exploration plan (no calibration) or the full plan predicted with a
    (rough) calibration, and a title for it. Nothing connects."""
    settings: GuidedSettings = guided_settings(cfg)
    start = cfg.robot.start_pose
    if start is None:
        raise InputError(f"{cfg.where}: robot.start_pose is needed to plan without the arm")
    if calibration_path is None:
        plan = Plan(tuple(exploration_poses(start, settings.explore_angle_deg,
                                            pivot_m=settings.explore_pivot_m)), settings.plan,
                    start)
        return plan, "exploration plan (the full plan follows from the first frames)"
    cal = load_calibration(calibration_path)
    plan_settings = settings.plan if n_poses is None else type(settings.plan)(
        **{**settings.plan.__dict__, "n_poses": n_poses})
    plan = plan_poses(cal.hand_eye, cfg.board, start, cfg.robot.limits, plan_settings)
    return plan, f"plan from {calibration_path}"

