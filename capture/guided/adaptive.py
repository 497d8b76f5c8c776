"""Adaptive stopping and next-pose choice for a guided capture.

Past ``min_frames`` frames with a detected board, every new frame triggers a quick solve (robust
cost, no bootstrap; intrinsics estimated from the frames so far when the cell has none) and the
camera's predicted 1-sigma error (covariance from the Jacobian at the solution) is compared with
the target. The next pose is the candidate whose information (:mod:`solver.information`) is
predicted to shrink the camera's error most. Before there is an estimate, poses are taken in plan
order.

The quick solve's covariance holds the intrinsics fixed, so it is an optimistic stopping signal;
the final solve reports bootstrap error bars, which include everything the frames vary.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from armcal.capture.guided.planner import PlannedPose
from armcal.capture.store.records import FrameRecord
from armcal.core.errors import ArmcalError
from armcal.solver import (
    FACTORY_INTRINSICS_PRIOR,
    BoardSpec,
    CalibrationProblem,
    Detection,
    HandEye,
    Intrinsics,
    NoiseModel,
    Observation,
    SolveOptions,
    estimate_intrinsics,
    frame_information,
    jacobian_uncertainty,
    rank_candidates,
    solve,
)

#: Stopping because the arm's own floor dominates needs this many frames: with fewer, poses near
#: the start show little of the arm's error, its level (hence the sampling part of the std) is
#: underestimated, and more frames spread wider still help (measured on the simulated cell:
#: 5.5 mm camera error at 10 frames, 2.6 mm at 30).
FLOOR_STOP_MIN_FRAMES = 20


@dataclass(frozen=True)
class StopTarget:
    """When to stop: camera 1-sigma per axis under these (mm, deg), or the frame budget spent.

    From a cell config, the values come validated from its ``plan:`` section
    (:class:`~armcal.capture.store.plan_config.PlanConfig`)."""

    translation_mm: float = 0.5
    rotation_deg: float = 0.05
    min_frames: int = 10
    max_frames: int = 30


@dataclass
class QuickEstimate:
    """The latest quick solve: model, its camera std per axis (mm, deg), frames it used, and
    the part of that std that more frames cannot shrink (the arm's common-mode floor)."""

    model: HandEye
    translation_std_mm: np.ndarray
    rotation_std_deg: np.ndarray
    n_frames: int
    corner_sigma_px: float
    floor_translation_mm: float = 0.0
    floor_rotation_deg: float = 0.0

    def sampling_std(self) -> tuple[float, float]:
        """Largest per-axis (mm, deg) std of the camera without the floor: what more frames
        can still shrink."""
        t = np.sqrt(np.maximum(self.translation_std_mm ** 2 - self.floor_translation_mm ** 2, 0))
        r = np.sqrt(np.maximum(self.rotation_std_deg ** 2 - self.floor_rotation_deg ** 2, 0))
        return float(t.max()), float(r.max())


def quick_estimate(setup: str, board: BoardSpec, intrinsics: Intrinsics | None,
                   observations: list[Observation], image_size: tuple[int, int],
                   detections: list[Detection]) -> QuickEstimate:
    """Solve the frames so far (robust cost) and read the camera's std from the Jacobian.

    Intrinsics are refined jointly, as the final solve does (given ones under the factory
    prior, estimated ones freely), so that their uncertainty is in the covariance."""
    estimated = intrinsics is None
    if estimated:
        intrinsics = estimate_intrinsics(detections, board, image_size).intrinsics
    problem = CalibrationProblem(setup, board, intrinsics, tuple(observations))
    result = solve(problem, SolveOptions(
        refine_intrinsics=True, intrinsics_prior=None if estimated else FACTORY_INTRINSICS_PRIOR))
    unc = jacobian_uncertainty(result, n_monte_carlo=16)
    axis = unc.transforms[next(iter(unc.transforms))]
    model = result.hand_eye
    floor = unc.floor or (0.0, 0.0)
    return QuickEstimate(model, np.asarray(axis.translation_std_mm),
                         np.asarray(axis.rotation_std_deg), len(result.used_frames),
                         float(result.residuals.corner_sigma_px), floor[0] * 1e3,
                         float(np.degrees(floor[1])))


@dataclass
class AdaptiveController:
    """Holds the estimate across a run; ``stop_reason`` and ``choose`` plug into the engine."""

    setup: str
    board: BoardSpec
    intrinsics: Intrinsics | None
    image_size: tuple[int, int]
    target: StopTarget
    detection_of: callable
    estimate: QuickEstimate | None = None
    history: list[tuple[int, float, float]] = field(default_factory=list)
    _estimated_at: int = -1

    def _found(self, frames: list[FrameRecord]):
        pairs = [(f, self.detection_of(f)) for f in frames]
        return [(f, d) for f, d in pairs if d.found and d.ids.size >= 6]

    def update(self, frames: list[FrameRecord]) -> QuickEstimate | None:
        """Re-solve when new frames arrived since the last estimate (min_frames reached)."""
        found = self._found(frames)
        if len(found) < self.target.min_frames or len(found) == self._estimated_at:
            return self.estimate
        obs = [Observation(f.id, f.T_base_tcp, d.ids, d.corners_px) for f, d in found]
        try:
            self.estimate = quick_estimate(self.setup, self.board, self.intrinsics, obs,
                                           self.image_size, [d for _, d in found])
        except ArmcalError:
            return self.estimate  # not determined yet: keep capturing
        self._estimated_at = len(found)
        e = self.estimate
        self.history.append((len(found), float(e.translation_std_mm.max()),
                             float(e.rotation_std_deg.max())))
        return e

    def stop_reason(self, frames: list[FrameRecord]) -> str | None:
        """A reason to stop now, or None to go on."""
        if len(frames) >= self.target.max_frames:
            return f"frame budget of {self.target.max_frames} spent"
        e = self.update(frames)
        if e is None:
            return None
        t, r = float(e.translation_std_mm.max()), float(e.rotation_std_deg.max())
        if t <= self.target.translation_mm and r <= self.target.rotation_deg:
            return (f"uncertainty target met after {e.n_frames} frames: camera std <= "
                    f"{t:.3f} mm and {r:.4f} deg per axis (targets {self.target.translation_mm} "
                    f"mm, {self.target.rotation_deg} deg)")
        ts, rs = e.sampling_std()
        enough = e.n_frames >= max(self.target.min_frames, FLOOR_STOP_MIN_FRAMES)
        if enough and ts <= self.target.translation_mm and rs <= self.target.rotation_deg:
            return (f"more frames will not help after {e.n_frames} frames: the camera std is "
                    f"{t:.3f} mm / {r:.4f} deg per axis, of which the arm's own common-mode "
                    f"error ({e.floor_translation_mm:.3f} mm / {e.floor_rotation_deg:.4f} deg) "
                    "cannot shrink; the part frames can shrink is within the targets "
                    f"({self.target.translation_mm} mm, {self.target.rotation_deg} deg)")
        return None

    def choose(self, remaining: list[PlannedPose], frames: list[FrameRecord]) -> int:
        """Index into ``remaining`` of the next pose to capture."""
        e = self.estimate
        if e is None or len(remaining) == 1:
            return 0
        noise = NoiseModel(corner_sigma_px=max(e.corner_sigma_px, 0.02))
        current = np.zeros((13, 13))
        for f, d in self._found(frames):
            current += frame_information(e.model, self.board, f.T_base_tcp, d.ids, noise)
        ranked = rank_candidates(e.model, self.board, current,
                                 [p.T_base_tcp for p in remaining], noise)
        return ranked[0][0]
