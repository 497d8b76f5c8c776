"""Pure calibration math for armcal: arrays and dataclasses in, dataclasses out.

Nothing in this package reads or writes files, prints, or imports ``capture`` or ``drivers``.

This module is the solver's public face: the layers above it (``drivers``, ``capture``) import
only the names below (``from armcal.solver import solve, Fit``), never its modules
(``tests/test_architecture.py`` checks it), so that the solver's inside can change without them.
Each name is imported when first used (module ``__getattr__``): ``armcal import`` loads no scipy
(docs/design.md, "Start-up cost"). The one module given whole is ``kinematics`` (the simulated
arm's forward kinematics).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

#: Public name -> the solver module that defines it, by idea.
SURFACE = {
    # the problem
    "CalibrationProblem": "armcal.solver.problem",
    "Observation": "armcal.solver.problem",
    "SolveOptions": "armcal.solver.problem",
    "BoardSpec": "armcal.solver.board",
    "board_from_dict": "armcal.solver.board",
    "Intrinsics": "armcal.solver.camera_model",
    "HandEye": "armcal.solver.handeye",
    "FACTORY_INTRINSICS_PRIOR": "armcal.solver.priors",
    # solving it
    "solve": "armcal.solver.refine",
    "hold_or_refine": "armcal.solver.prior_choice",
    "choose_pose_model": "armcal.solver.model_choice",
    "cross_validate": "armcal.solver.cross_validation",
    "bootstrap": "armcal.solver.uncertainty",
    "jacobian_uncertainty": "armcal.solver.uncertainty",
    "BOOTSTRAP_METHODS": "armcal.solver.uncertainty",
    "single_threaded": "armcal.solver.blas_threads",
    # the fit (the calibration file's sections)
    "Fit": "armcal.solver.fit",
    "Convergence": "armcal.solver.fit",
    "Residuals": "armcal.solver.fit",
    "FrameNote": "armcal.solver.fit",
    "FrameUse": "armcal.solver.fit",
    "PoseCorrection": "armcal.solver.fit",
    "Uncertainty": "armcal.solver.uncertainty",
    "CrossValidation": "armcal.solver.cross_validation",
    # its analysis
    "analyse": "armcal.solver.analysis",
    "Analysis": "armcal.solver.analysis",
    "PoseModelChoice": "armcal.solver.analysis",
    "RobotErrorLevel": "armcal.solver.analysis",
    "SquarePrior": "armcal.solver.analysis",
    "StartShift": "armcal.solver.analysis",
    "Verdict": "armcal.solver.analysis",
    "intrinsics_change": "armcal.solver.analysis",
    "ObservabilityReport": "armcal.solver.observability",
    "PriorDecision": "armcal.solver.prior_choice",
    "diagnose": "armcal.solver.gross",
    "Diagnosis": "armcal.solver.gross",
    "Alternative": "armcal.solver.gross",
    "setup_reading": "armcal.solver.gross",
    # detection
    "detect_board": "armcal.solver.detection.cascade",
    "Detection": "armcal.solver.detection.types",
    "DetectorSettings": "armcal.solver.detection.types",
    "check_board_size": "armcal.solver.detection.board_probe",
    "code_bits": "armcal.solver.targets",
    "marker_turns": "armcal.solver.targets",
    # intrinsics
    "estimate_intrinsics": "armcal.solver.intrinsics",
    "IntrinsicsEstimate": "armcal.solver.intrinsics",
    "intrinsics_from_dict": "armcal.solver.intrinsics",
    "intrinsics_to_dict": "armcal.solver.intrinsics",
    # geometry and validation
    "project_board": "armcal.solver.camera_model",
    "project_points": "armcal.solver.camera_model",
    "board_pose": "armcal.solver.initial_guess",
    "validate": "armcal.solver.validation",
    "ValidationReport": "armcal.solver.validation",
    "DEFAULT_THRESHOLDS": "armcal.solver.validation",
    "drift": "armcal.solver.validation",
    "DriftReport": "armcal.solver.validation",
    # capture planning
    "NoiseModel": "armcal.solver.information",
    "frame_information": "armcal.solver.information",
    "rank_candidates": "armcal.solver.information",
}
#: Modules of the solver given whole.
MODULES = ("kinematics",)

__all__ = [*SURFACE, *MODULES]

if TYPE_CHECKING:  # for static readers; at run time names load on first use
    from armcal.solver import kinematics
    from armcal.solver.analysis import (
        Analysis,
        PoseModelChoice,
        RobotErrorLevel,
        SquarePrior,
        StartShift,
        Verdict,
        analyse,
        intrinsics_change,
    )
    from armcal.solver.blas_threads import single_threaded
    from armcal.solver.board import BoardSpec, board_from_dict
    from armcal.solver.camera_model import Intrinsics, project_board, project_points
    from armcal.solver.cross_validation import CrossValidation, cross_validate
    from armcal.solver.detection.board_probe import check_board_size
    from armcal.solver.detection.cascade import detect_board
    from armcal.solver.detection.types import Detection, DetectorSettings
    from armcal.solver.fit import Convergence, Fit, FrameNote, FrameUse, PoseCorrection, Residuals
    from armcal.solver.gross import Alternative, Diagnosis, diagnose, setup_reading
    from armcal.solver.handeye import HandEye
    from armcal.solver.information import NoiseModel, frame_information, rank_candidates
    from armcal.solver.initial_guess import board_pose
    from armcal.solver.intrinsics import (
        IntrinsicsEstimate,
        estimate_intrinsics,
        intrinsics_from_dict,
        intrinsics_to_dict,
    )
    from armcal.solver.model_choice import choose_pose_model
    from armcal.solver.observability import ObservabilityReport
    from armcal.solver.prior_choice import PriorDecision, hold_or_refine
    from armcal.solver.priors import FACTORY_INTRINSICS_PRIOR
    from armcal.solver.problem import CalibrationProblem, Observation, SolveOptions
    from armcal.solver.refine import solve
    from armcal.solver.targets import code_bits, marker_turns
    from armcal.solver.uncertainty import (
        BOOTSTRAP_METHODS,
        Uncertainty,
        bootstrap,
        jacobian_uncertainty,
    )
    from armcal.solver.validation import (
        DEFAULT_THRESHOLDS,
        DriftReport,
        ValidationReport,
        drift,
        validate,
    )


def __getattr__(name: str):
    if name in SURFACE:
        value = getattr(import_module(SURFACE[name]), name)
        globals()[name] = value  # once: the next lookup does not come here
        return value
    if name in MODULES:
        return import_module(f"armcal.solver.{name}")
    raise AttributeError(f"module 'armcal.solver' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
