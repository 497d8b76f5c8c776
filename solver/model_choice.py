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
from armcal.solver.analysis import PoseModelChoice
from armcal.solver.cross_validation import CrossValidation, cross_validate
from armcal.solver.fit import Fit
from armcal.solver.problem import CalibrationProblem, SolveOptions
from armcal.solver.refine import solve

#: The exact-pose model must predict held-out frames this much better to be chosen.
MARGIN = 0.05


def exact_pose_options(options: SolveOptions) -> SolveOptions:
    """The same solve with the robot poses taken as exact (no corrections, no rejection)."""
    return dataclasses.replace(options, cost="plain")


@dataclass(frozen=True)
class ModelChoice:
    """The comparison and its outcome.

    Attributes:
        record: which model was chosen and both models' held-out RMS (px, same folds).
        fit: the solution of the chosen model (the exact-pose one carries the corrections
            model's estimate of the arm's level in ``arm_level``, for its error bars' floor,
            and the frames that model rejected).
        cross_validation: the chosen model's cross-validation.
        problem: the problem ``fit`` refers to (its ``frame_indices``): the given one, or for
            the exact-pose model the frames the correction model kept.
        note: one line saying what was compared and chosen.
        findings: what a user must read about the choice (the exact-pose model chosen).
    """

    record: PoseModelChoice
    fit: Fit
    cross_validation: CrossValidation
    problem: CalibrationProblem
    note: str
    findings: tuple[str, ...] = ()

    @property
    def chosen(self) -> str:
        return self.record.chosen

    @property
    def held_out_corrections_px(self) -> float:
        return self.record.held_out_corrections_px

    @property
    def held_out_exact_px(self) -> float:
        """The exact-pose model's held-out RMS (inf when it could not be cross-validated)."""
        other = self.record.held_out_reported_px
        return float("inf") if other is None else other


def choose_pose_model(problem: CalibrationProblem, robust: Fit, folds: int,
                      seed: int = 0) -> ModelChoice:
    """Cross-validate the robust fit's model and the exact-pose model on the same folds of the
    frames it used; re-solve with the exact-pose model when it predicts held-out frames better
    by more than MARGIN. Raises ArmcalError when cross-validation cannot run."""
    cv_robust = cross_validate(problem, robust, folds=folds, seed=seed)
    kept = problem.subset(robust.frame_indices)
    # nothing rejected: the same frames, so the same closed-form start (it is deterministic)
    all_kept = tuple(robust.frame_indices) == tuple(range(len(problem.observations)))
    guess = robust.initial_guess if all_kept else None
    try:
        # the same folds: the same number of used frames, in the same order
        exact = solve(kept, exact_pose_options(robust.options), guess=guess)
        cv_exact = cross_validate(kept, exact, folds=folds, seed=seed)
    except ArmcalError:
        cv_exact = None
    a = cv_robust.held_out_rms_px
    b = cv_exact.held_out_rms_px if cv_exact is not None else float("inf")
    reported = float(b) if b < float("inf") else None
    if not b < (1 - MARGIN) * a:
        return ModelChoice(PoseModelChoice("pose corrections", float(a), reported), robust,
                           cv_robust, problem,
                           f"robot pose model: per-frame corrections (held out {a:.3f} px; with "
                           f"the poses as reported {b:.3f} px)")
    level = robust.robot_sigma
    fit = dataclasses.replace(exact, arm_level=level, frames=dataclasses.replace(
        exact.frames, rejected=robust.frames.rejected),
        choice_covariance=robust.choice_covariance)
    finding = (f"the robot poses as reported predict frames left out better ({b:.3f} px) than "
               f"the per-frame pose-correction model ({a:.3f} px): this arm's errors are shared "
               "by nearby poses, so the solution takes its poses as exact; the arm's level "
               f"({level.translation_m * 1e3:.3f} mm per axis, from the correction model) sets "
               "the error bars' floor")
    cv = dataclasses.replace(cv_exact, in_sample_rms_px=float(fit.residuals.rms_px))
    return ModelChoice(PoseModelChoice("poses as reported", float(a), reported), fit, cv, kept,
                       f"robot pose model: poses as reported (held out {b:.3f} px; with "
                       f"per-frame corrections {a:.3f} px)", (finding,))
