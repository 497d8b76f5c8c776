"""A guided capture session: explore around the start pose, estimate the cell, plan, capture
adaptively until the uncertainty target is met, all resumable.

Phases (the plan is saved in ``SESSION/plan.yaml`` before anything moves, and again when the
second phase is planned):
1. explore: the start pose and small tool rotations about two axes (the board stays in view);
2. estimate the cell from those frames (quick solve) and plan candidates that keep the whole
   board in view (:mod:`capture.guided.planner`);
3. capture candidates chosen by predicted information until the target or budget
   (:mod:`capture.guided.adaptive`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from armcal.capture.guided.adaptive import AdaptiveController, StopTarget
from armcal.capture.guided.engine import (
    CaptureEngine,
    CaptureOutcome,
    CaptureSettings,
    CaptureUI,
    PlanDeclined,
)
from armcal.capture.guided.planner import Plan, PlannedPose, PlanSettings, plan_poses
from armcal.capture.store.session import SessionWriter
from armcal.capture.store.yaml_io import load_yaml, save_yaml
from armcal.core.errors import DegenerateDataError
from armcal.core.transforms import make_T
from armcal.drivers.protocols import Arm, Camera
from armcal.solver import BoardSpec, Detection, DetectorSettings, Intrinsics, detect_board

PLAN_FILE = "plan.yaml"


@dataclass(frozen=True)
class GuidedSettings:
    """Settings of a guided session (angles in degrees)."""

    explore_angle_deg: float = 10.0
    explore_pivot_m: float = 0.0
    target: StopTarget = field(default_factory=StopTarget)
    plan: PlanSettings = field(default_factory=lambda: PlanSettings(n_poses=40))
    capture: CaptureSettings = field(default_factory=CaptureSettings)


def exploration_poses(start: np.ndarray, angle_deg: float, step_m: float = 0.04,
                      pivot_m: float = 0.0) -> list[PlannedPose]:
    """The start pose and four nearby poses: turned by ``angle_deg`` about the tcp x and y axes
    through a pivot ``pivot_m`` along the tool z axis, each also shifted by ``step_m`` along a
    different base direction (rotations about one point alone leave the scale, hence the square
    size and the camera distance, undetermined).

    Eye-to-hand: pivot 0 (the board is near the TCP). Eye-in-hand: pivot about where the camera
    looks (the board's distance), so that the board stays in view while the camera turns.
    """
    poses = [np.asarray(start, float)]
    axes = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0))
    shifts = ((1, 0, 0), (0, 1, 0), (0, 0, 1), (-0.7071, -0.7071, 0))
    pivot = make_T(np.eye(3), [0.0, 0.0, pivot_m])
    for axis, shift in zip(axes, shifts):
        R = Rotation.from_rotvec(np.radians(angle_deg) * np.array(axis, float)).as_matrix()
        T = start @ pivot @ make_T(R, np.zeros(3)) @ np.linalg.inv(pivot)
        T[:3, 3] += step_m * np.array(shift)
        poses.append(T)
    return [PlannedPose(k, T) for k, T in enumerate(poses)]


def save_plan(writer: SessionWriter, plan: Plan, phase: str) -> None:
    data = plan.to_dict()
    data["phase"] = phase
    save_yaml(writer.path / PLAN_FILE, data)


def load_plan(path: Path) -> tuple[Plan, str] | None:
    """The plan saved in a session folder and its phase, or None when there is none."""
    file = Path(path) / PLAN_FILE
    if not file.exists():
        return None
    data = load_yaml(file, "plan")
    return Plan.from_dict(data, str(file)), str(data.get("phase", "explore"))


@dataclass
class GuidedSession:
    """Runs the phases on devices; ``confirm_plan`` is asked before each phase moves the arm."""

    arm: Arm
    camera: Camera
    writer: SessionWriter
    ui: CaptureUI
    setup: str
    board: BoardSpec
    intrinsics: Intrinsics | None
    image_size: tuple[int, int]
    settings: GuidedSettings = field(default_factory=GuidedSettings)
    detector: DetectorSettings = field(default_factory=DetectorSettings)
    controller: AdaptiveController | None = None
    detections: dict = field(default_factory=dict)

    def detect(self, image: np.ndarray) -> Detection:
        return detect_board(image, self.board, self.detector)

    def _engine(self) -> CaptureEngine:
        engine = CaptureEngine(self.arm, self.camera, self.writer, self.detect, self.ui,
                               self.settings.capture)
        engine.detections = self.detections  # shared: frames detected once, in any run
        return engine

    def detection_of(self, frame) -> Detection:
        """Detection of a stored frame (from this run, else detected from the stored image)."""
        if frame.id not in self.detections:
            self.detections[frame.id] = self.detect(self.writer.session.read_image(frame))
        return self.detections[frame.id]

    def run(self, start_T_base_tcp: np.ndarray, confirm_plan) -> CaptureOutcome:
        """All phases from ``start_T_base_tcp`` (or continuing the saved plan on resume)."""
        saved = load_plan(self.writer.path)
        if saved is None:
            explore = Plan(tuple(exploration_poses(
                start_T_base_tcp, self.settings.explore_angle_deg,
                pivot_m=self.settings.explore_pivot_m)),
                           self.settings.plan, start_T_base_tcp)
            if not confirm_plan(explore, "explore"):
                raise PlanDeclined("the exploration plan was not confirmed; nothing moved")
            save_plan(self.writer, explore, "explore")
            saved = (explore, "explore")
        plan, phase = saved
        engine = self._engine()
        outcome = engine.run(plan) if phase == "explore" else CaptureOutcome()
        if phase == "explore":
            plan = self._plan_second_phase(plan, confirm_plan)
        self.controller = AdaptiveController(self.setup, self.board, self.intrinsics,
                                             self.image_size, self.settings.target,
                                             self.detection_of)
        engine = self._engine()
        second = engine.run(plan, stop_rule=self.controller.stop_reason,
                            choose_next=self.controller.choose)
        outcome.frames += second.frames
        outcome.skipped += second.skipped
        outcome.ended, outcome.stop_message = second.ended, second.stop_message
        return outcome

    def _plan_second_phase(self, explore: Plan, confirm_plan) -> Plan:
        controller = AdaptiveController(self.setup, self.board, self.intrinsics, self.image_size,
                                        StopTarget(min_frames=3), self.detection_of)
        estimate = controller.update(self.writer.frames)
        if estimate is None:
            found = sum(self.detection_of(f).found for f in self.writer.frames)
            raise DegenerateDataError(
                f"the board was found in {found} of {len(self.writer.frames)} exploration "
                "frames; at least 3 are needed to estimate the cell. Move the start pose so the "
                "whole board is in view, nearer the image centre")
        candidates = plan_poses(estimate.model, self.board, explore.start_T_base_tcp,
                                self.arm.limits, self.settings.plan,
                                is_allowed=self.arm.check_reachable)
        offset = len(explore.poses)
        poses = explore.poses + tuple(PlannedPose(offset + p.index, p.T_base_tcp, p.image_cell,
                                                  p.depth_m, p.tilt_deg)
                                      for p in candidates.poses)
        plan = Plan(poses, self.settings.plan, explore.start_T_base_tcp)
        if not confirm_plan(plan, "adaptive"):
            raise PlanDeclined("the adaptive plan was not confirmed; the arm stopped after the "
                               "exploration poses (--resume asks again)")
        save_plan(self.writer, plan, "adaptive")
        return plan
