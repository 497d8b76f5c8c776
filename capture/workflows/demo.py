"""``armcal demo``: the whole guided session on a simulated cell, checked against its truth.

Explore, plan, capture adaptively, solve (bootstrap error bars, cross-validation), capture fresh
held-out poses and validate on them, then compare the result with the simulated truth.
:func:`run_demo` is a generator of small events (a stage begins, the capture ended, the solve
wrote its file, the validation ran, the comparison), so the caller shows each as it comes and
nothing here prints; the caller (the CLI, the composition root) gives the devices.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armcal.capture.guided.session import load_plan
from armcal.capture.store.cell_config import CellConfig
from armcal.capture.workflows.calibrate import SavedCalibration, solve_and_save
from armcal.capture.workflows.capture import (
    CaptureRun,
    ConfirmPlan,
    capture_validation_poses,
    run_capture,
)
from armcal.capture.workflows.offline import SolveRequest
from armcal.capture.workflows.ui import UI
from armcal.capture.workflows.validate import (
    ValidationOutcome,
    thresholds_from,
    validate_session,
)
from armcal.core.transforms import rotation_angle_between
from armcal.drivers.protocols import Arm, Camera
from armcal.solver import HandEye

#: Fresh poses the demo validates on.
VALIDATION_POSES = 6
#: Cross-validation folds of the demo's solve.
FOLDS = 5


@dataclass(frozen=True)
class TruthComparison:
    """A calibration against the truth: per transform (position mm, rotation deg); square
    size solved and true (mm)."""

    transforms: dict
    square_size_mm: tuple[float, float]


def compare_with_truth(solved: HandEye, truth: HandEye) -> TruthComparison:
    """Errors of ``solved`` against ``truth`` (same setup)."""
    out = {}
    for name, T in solved.transforms.items():
        T_true = truth.transforms[name]
        out[name] = (float(np.linalg.norm(T[:3, 3] - T_true[:3, 3]) * 1000),
                     float(np.degrees(rotation_angle_between(T, T_true))))
    return TruthComparison(out, (solved.square_size * 1000, truth.square_size * 1000))


@dataclass(frozen=True)
class DemoStage:
    """A part of the demo begins (capture, solve, validation, comparison)."""

    title: str


@dataclass(frozen=True)
class DemoCaptured:
    """A capture ended: the guided one (``run``, and the poses its plan had), or the one of
    fresh poses for validation (``run`` None)."""

    run: CaptureRun | None
    n_planned: int = 0


@dataclass(frozen=True)
class DemoSolved:
    """The solve, and the calibration file it wrote."""

    saved: SavedCalibration


@dataclass(frozen=True)
class DemoValidated:
    """The validation on the fresh poses."""

    outcome: ValidationOutcome


@dataclass(frozen=True)
class DemoCompared:
    """The result beside the truth, and what it took: frames captured, times (s), folders."""

    truth: TruthComparison
    saved: SavedCalibration
    camera_transform: str
    n_captured: int
    capture_s: float
    solve_s: float
    started: float
    out: Path

    @property
    def wall_s(self) -> float:
        """Seconds since the demo started, now."""
        return time.monotonic() - self.started


DemoEvent = DemoStage | DemoCaptured | DemoSolved | DemoValidated | DemoCompared


def run_demo(cfg: CellConfig, out: Path, *, arm: Arm, camera: Camera, truth: HandEye,
             confirm_plan: ConfirmPlan, ui: UI, n_bootstrap: int = 100) -> Iterator[DemoEvent]:
    """The demo on the simulated cell ``cfg`` (its devices ``arm`` and ``camera``, its
    ``truth``), into ``out/session`` and ``out/validation``; yields each step's event."""
    started = time.monotonic()
    out = Path(out)
    yield DemoStage("guided capture on the simulated cell")
    run = run_capture(cfg, out / "session", arm=arm, camera=camera, ui=ui,
                      confirm_plan=confirm_plan)
    saved_plan = load_plan(out / "session")
    yield DemoCaptured(run, len(saved_plan[0].poses) if saved_plan else 0)
    capture_s = time.monotonic() - started
    yield DemoStage("solve")
    saved = solve_and_save(out / "session", cfg, SolveRequest(n_bootstrap=n_bootstrap,
                                                              folds=FOLDS), ui)
    yield DemoSolved(saved)
    solve_s = time.monotonic() - started - capture_s
    yield DemoStage("validation on fresh poses")
    capture_validation_poses(cfg, saved.path, out / "validation", VALIDATION_POSES, arm=arm,
                             camera=camera, ui=ui, confirm_plan=confirm_plan)
    yield DemoCaptured(None)
    yield DemoValidated(validate_session(saved.path, out / "validation",
                                         thresholds_from(cfg.validation), ui))
    yield DemoStage("against the simulated truth")
    yield DemoCompared(compare_with_truth(saved.solved.calibration.hand_eye, truth), saved,
                       cfg.setup.camera_transform, len(run.writer.frames), capture_s, solve_s,
                       started, out)
