"""A captured session solved and its calibration file written, under the cell config's frame
names: the last step of ``armcal capture`` and of ``armcal demo``.

The file is ``SESSION/calibration.yaml`` unless another target is given; it carries the
session's facts (id, TCP offsets) as ``armcal solve`` writes them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from armcal.capture.store.calibration_file import CalibrationFile
from armcal.capture.store.calibration_frames import FrameNames
from armcal.capture.store.cell_config import CellConfig
from armcal.capture.workflows.offline import SolveOutcome, SolveRequest, solve_session
from armcal.capture.workflows.ui import UI


@dataclass(frozen=True)
class SavedCalibration:
    """A solve, the calibration file as written, and where."""

    solved: SolveOutcome
    calibration: CalibrationFile
    path: Path


def solve_and_save(session_dir: Path, cfg: CellConfig, request: SolveRequest | None = None,
                   ui: UI | None = None, target: Path | None = None) -> SavedCalibration:
    """Solve ``session_dir`` (:func:`~armcal.capture.workflows.offline.solve_session`) and write
    the calibration to ``target`` (default ``SESSION/calibration.yaml``) under ``cfg``'s frame
    names."""
    request = dataclasses.replace(request or SolveRequest(), out=target, write=True,
                                  frame_names=cfg.frame_names.frame_names(FrameNames()))
    solved = solve_session(session_dir, request, ui)
    return SavedCalibration(solved, solved.calibration, solved.written_to)
