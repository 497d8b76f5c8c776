"""Which robot pose model predicts this cell better: per-frame pose corrections, or the poses as
reported? Chosen by cross-validation on the same folds (docs/method.md, "Robot error").

The pose-correction model (the robust cost) is right for an arm whose pose errors are
independent from frame to frame. Real arms' errors are kinematic and smooth in the pose; on some
cells a fit that takes the poses as exact predicts frames it did not see better, because the
error it absorbs is shared by nearby poses (measured on the real KUKA set: held out 1.25 px for
poses as reported against 1.72 px with corrections; on the realistic simulated cells and the ABB
set the corrections win). What the calibration is for is predicting where things are from the
poses the arm reports, so the model that predicts held-out frames better is used, and the
result says which and why. Both keep the same priors (square size, intrinsics).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from armcal.core.errors import ArmcalError
from armcal.solver.cross_validation import CrossValidation, cross_validate
from armcal.solver.problem import CalibrationProblem, SolveOptions
from armcal.solver.refine import solve
from armcal.solver.result import CalibrationResult

#: The exact-pose model must predict held-out frames this much better to be chosen.
MARGIN = 0.05


def exact_pose_options(options: SolveOptions) -> SolveOptions:
    """The same solve with the robot poses taken as exact (no corrections, no rejection)."""
    return dataclasses.replace(options, cost="plain")


@dataclass(frozen=True)
class ModelChoice:
    """The comparison and its outcome.

    Attributes:
        chosen: ``"pose corrections"`` or ``"poses as reported"``.
        held_out_corrections_px, held_out_exact_px: held-out RMS of each model (same folds).
        result: the solution of the chosen model (the exact-pose one carries the corrections
            model's estimate of the arm's level in ``arm_level``, for its error bars' floor).
        cross_validation: the chosen model's cross-validation.
        problem: the problem ``result`` refers to (its ``frame_indices``): the given one, or
            for the exact-pose model the frames the correction model kept.
        note: one line saying what was compared and chosen.
    """

    chosen: str
    held_out_corrections_px: float
    held_out_exact_px: float
    result: CalibrationResult
    cross_validation: CrossValidation
    problem: CalibrationProblem
    note: str


def choose_pose_model(problem: CalibrationProblem, robust: CalibrationResult, folds: int,
                      seed: int = 0) -> ModelChoice:
    """Cross-validate the robust ``robust`` result's model and the exact-pose model on the same
    folds of the frames it used; re-solve with the exact-pose model when it predicts held-out
    frames better by more than MARGIN. Raises ArmcalError when cross-validation cannot run."""
    cv_robust = cross_validate(problem, robust, folds=folds, seed=seed)
    kept = problem.subset(robust.frame_indices)
    # nothing rejected: the same frames, so the same closed-form start (it is deterministic)
    all_kept = tuple(robust.frame_indices) == tuple(range(len(problem.observations)))
    guess = robust.initial_guess if all_kept else None
    try:
        # the same folds: the same number of used frames, in the same order
        exact_result = solve(kept, exact_pose_options(robust.options), guess=guess)
        cv_exact = cross_validate(kept, exact_result, folds=folds, seed=seed)
    except ArmcalError:
        cv_exact = None
    a = cv_robust.held_out_rms_px
    b = cv_exact.held_out_rms_px if cv_exact is not None else float("inf")
    record = {"held_out_corrections_px": round(float(a), 4),
              "held_out_reported_px": round(float(b), 4) if b < float("inf") else None}
    if not b < (1 - MARGIN) * a:
        robust = dataclasses.replace(robust, pose_model={"chosen": "pose corrections", **record})
        return ModelChoice("pose corrections", a, b, robust, cv_robust, problem,
                           f"robot pose model: per-frame corrections (held out {a:.3f} px; with "
                           f"the poses as reported {b:.3f} px)")
    result = dataclasses.replace(
        exact_result, arm_level=robust.robot_sigma,
        rejected_frames=robust.rejected_frames,
        pose_model={"chosen": "poses as reported", **record},
        warnings=exact_result.warnings + (
            f"the robot poses as reported predict frames left out better ({b:.3f} px) than the "
            f"per-frame pose-correction model ({a:.3f} px): this arm's errors are shared by "
            "nearby poses, so the solution takes its poses as exact; the arm's level "
            f"({robust.robot_sigma_translation_m * 1e3:.3f} mm per axis, from the correction "
            "model) sets the error bars' floor",))
    cv = dataclasses.replace(cv_exact, in_sample_rms_px=float(result.rms_px))
    return ModelChoice("poses as reported", a, b, result, cv, kept,
                       f"robot pose model: poses as reported (held out {b:.3f} px; with "
                       f"per-frame corrections {a:.3f} px)")
