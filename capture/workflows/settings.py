"""Settings of a guided session, derived once from the cell config's typed sections."""

from __future__ import annotations

from armcal.capture.guided.adaptive import StopTarget
from armcal.capture.guided.engine import CaptureSettings
from armcal.capture.guided.planner import PlanSettings
from armcal.capture.guided.session import GuidedSettings
from armcal.capture.store.cell_config import CellConfig
from armcal.core.frames import Setup

#: Default exploration pivot for a wrist camera: a point near the board, m along tool z.
EYE_IN_HAND_PIVOT_M = 0.5


def guided_settings(cfg: CellConfig) -> GuidedSettings:
    """GuidedSettings from the cell config (``plan:`` and ``robot.limits`` / ``settle`` /
    ``recovery``), all validated at load."""
    plan = cfg.plan
    target = StopTarget(translation_mm=plan.translation_mm, rotation_deg=plan.rotation_deg,
                        min_frames=plan.min_frames, max_frames=plan.max_frames)
    pivot = plan.explore_pivot_m
    if pivot is None:  # eye-in-hand: turn the camera about a point near the board
        pivot = EYE_IN_HAND_PIVOT_M if cfg.setup == Setup.EYE_IN_HAND else 0.0
    limits = cfg.robot.limits
    capture = CaptureSettings(kind="joint", speed=0.8 * limits.max_joint_speed,
                              acceleration=0.8 * limits.max_joint_acceleration,
                              settle=cfg.robot.settle, recovery=cfg.robot.recovery)
    return GuidedSettings(plan.explore_angle_deg, pivot, target,
                          PlanSettings(**plan.pose_settings()), capture)
