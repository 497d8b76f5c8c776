"""k-fold cross-validation over frames: held-out reprojection error beside the in-sample one.

Good residuals do not prove an accurate calibration; a model that predicts frames it was not fitted
on comes closer. Each fold solves on the other frames (same options) and predicts the held-out
frames from their reported robot poses alone (no per-frame pose correction can be fitted to a frame
the solve did not see).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from armcal.core.errors import ArmcalError
from armcal.core.schema import stored
from armcal.solver.fit import Fit
from armcal.solver.problem import CalibrationProblem
from armcal.solver.validation import frame_errors


@dataclass(frozen=True)
class CrossValidation:
    """Held-out and in-sample RMS (px and mm at the board), per fold and per held-out frame
    (the calibration file's ``cross_validation``)."""

    folds: int = stored()
    held_out_rms_px: float = stored(decimals=5)
    held_out_rms_mm: float = stored(decimals=5)
    in_sample_rms_px: float = stored(decimals=5)
    per_fold_held_out_rms_px: tuple[float, ...] = stored(decimals=5)
    per_frame_held_out_rms_px: dict[str, float] = stored(decimals=4)
    failed_folds: tuple[str, ...] = stored()
    file_derived: ClassVar[tuple[str, ...]] = ("measures",)

    @property
    def measures(self) -> str:
        return ("reprojection error of frames left out of the solve, predicted from their "
                "reported robot poses (px; mm at the board)")


def fold_options(result: Fit):
    """The result's options for a fold's solve: the arm's error level the result estimated,
    held (re-estimating it in every fold cost 60 % of the cross-validation and moved the
    held-out RMS by 0.07 % on the realistic simulated cells; bench/bench_speed.py)."""
    opt = result.options
    if not opt.estimate_robot_sigma or result.robot_sigma is None:
        return opt
    return dataclasses.replace(opt, estimate_robot_sigma=False,
                               robot_sigma_translation_m=result.robot_sigma.translation_m,
                               robot_sigma_rotation_rad=result.robot_sigma.rotation_rad)


#: ``cross_validate``'s ways of solving a fold.
CV_METHODS = ("one-step", "re-solve")


def cross_validate(problem: CalibrationProblem, result: Fit, folds: int = 5,
                   seed: int = 0, options=None, method: str | None = None) -> CrossValidation:
    """k-fold cross-validation over the frames ``result`` used (seeded fold assignment; the
    same folds for any result with the same number of used frames).

    ``method`` "one-step" (default, unless the trimmed cost or ``options`` are given): each
    fold's solution is one Gauss-Newton step from the
    result without the fold's frames (:func:`armcal.solver.bootstrap_linear.one_step_models`;
    the result's own model, rejections and arm level; ``options`` must be None). "re-solve":
    each fold solved again with ``options`` (default :func:`fold_options`), warm-started from
    the result. Measured: the held-out RMS of the two agree to 1 % (bench/bench_speed.py)."""
    from armcal.solver.initial_guess import initial_guess
    from armcal.solver.refine import solve

    if method is None:
        method = "re-solve" if options is not None or result.cost == "trimmed" else "one-step"
    if method not in CV_METHODS or (method == "one-step" and options is not None):
        raise ValueError(f"cross-validation method {method!r} with options {options!r}")
    used = list(result.frame_indices)
    k = min(int(folds), len(used))
    if k < 2:
        raise ArmcalError(f"cross-validation needs at least 2 folds and frames, got {k}")
    order = np.random.default_rng(seed).permutation(len(used))
    assignment = {used[j]: int(n % k) for n, j in enumerate(order)}
    stepped = degenerate = None
    if method == "one-step":
        from armcal.solver.bootstrap_linear import one_step_models
        from armcal.solver.observability import degenerate_subsets

        stepped = one_step_models(problem, result, [
            [p for p, i in enumerate(used) if assignment[i] != fold] for fold in range(k)])
        # check_problem's tests on every fold at once; it runs (for its message) only on the
        # folds they refuse
        degenerate = degenerate_subsets(problem, [[i for i in used if assignment[i] != fold]
                                                  for fold in range(k)])
    per_fold, per_frame, failed, sq_px, sq_mm = [], {}, [], [], []
    for fold in range(k):
        test = [i for i in used if assignment[i] == fold]
        train = [i for i in used if assignment[i] != fold]
        try:
            if stepped is not None:
                if degenerate[fold]:
                    _check_fold(problem, train)
                model = stepped[fold]
            else:
                sub = problem.subset(train)
                start = initial_guess(sub, warm=(result.hand_eye.T_mount_camera,
                                                 result.hand_eye.T_mount_board))
                model = solve(sub, options or fold_options(result), guess=start).hand_eye
        except ArmcalError as exc:
            failed.append(f"fold {fold + 1}: {exc}")
            continue
        fold_sq = []
        for i in test:
            obs = problem.observations[i]
            summary, e_px, e_mm = frame_errors(model, problem.board, obs)
            per_frame[obs.frame_id] = summary.rms_px
            fold_sq.append(e_px ** 2)
            sq_px.append(e_px ** 2)
            sq_mm.append(e_mm ** 2)
        per_fold.append(float(np.sqrt(np.mean(np.concatenate(fold_sq)))))
    if not sq_px:
        raise ArmcalError("cross-validation: every fold failed to solve: " + "; ".join(failed))
    return CrossValidation(k, float(np.sqrt(np.mean(np.concatenate(sq_px)))),
                           float(np.sqrt(np.mean(np.concatenate(sq_mm)))),
                           float(result.residuals.rms_px), tuple(per_fold), per_frame,
                           tuple(failed))


def _check_fold(problem: CalibrationProblem, train: list[int]) -> None:
    """DegenerateDataError when a fold's training frames cannot determine the transforms."""
    from armcal.solver.observability import check_problem

    check_problem(problem, frames=train)
