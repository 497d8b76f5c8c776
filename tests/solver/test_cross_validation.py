"""Cross-validation (armcal.solver.cross_validation): held-out frames are predicted from their
reported poses by a solution that did not see them.

The default solves each fold by one Gauss-Newton step from the full solution without the fold's
frames; re-solving each fold is the reference. Measured on realistic scenes (the arm's 1.5 mm
kinematic error, factory intrinsics; 12-60 frames): the held-out RMS agree to 0.3 % (12 frames)
and 0.02 % (25 and more); bound 1 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from armcal.core.errors import ArmcalError
from armcal.solver.cross_validation import cross_validate
from armcal.solver.model_choice import exact_pose_options
from armcal.solver.priors import FACTORY_INTRINSICS_PRIOR
from armcal.solver.problem import SolveOptions
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene

REALISTIC = SceneConfig(n_poses=20, kinematic_error_mm=1.5, focal_error=0.01,
                        robot_sigma_translation_m=0.0, robot_sigma_rotation_rad=0.0)


@pytest.fixture(scope="module")
def realistic():
    problem, truth = make_scene(3, REALISTIC)
    return problem, solve(problem, SolveOptions(intrinsics_prior=FACTORY_INTRINSICS_PRIOR))


def test_one_step_folds_match_re_solved_folds(realistic):
    problem, result = realistic
    step = cross_validate(problem, result, folds=5)
    full = cross_validate(problem, result, folds=5, method="re-solve")
    assert step.held_out_rms_px == pytest.approx(full.held_out_rms_px, rel=0.01)
    np.testing.assert_allclose(step.per_fold_held_out_rms_px, full.per_fold_held_out_rms_px,
                               rtol=0.03)
    assert set(step.per_frame_held_out_rms_px) == set(full.per_frame_held_out_rms_px)
    # held-out frames are predicted worse than the fit (after corrections) describes them
    assert step.held_out_rms_px > 3 * step.in_sample_rms_px


def test_one_step_folds_match_for_the_poses_as_reported(realistic):
    problem, result = realistic
    kept = problem.subset(result.frame_indices)
    exact = solve(kept, exact_pose_options(result.options))
    step = cross_validate(kept, exact, folds=5)
    full = cross_validate(kept, exact, folds=5, method="re-solve")
    assert step.held_out_rms_px == pytest.approx(full.held_out_rms_px, rel=0.01)
    # the fit with the poses as reported is its own residual: held out is close to it
    assert exact.residuals.rms_px < step.held_out_rms_px < 1.5 * exact.residuals.rms_px


def test_folds_are_seeded_and_too_few_frames_refused(realistic):
    problem, result = realistic
    a = cross_validate(problem, result, folds=4, seed=1)
    b = cross_validate(problem, result, folds=4, seed=1)
    c = cross_validate(problem, result, folds=4, seed=2)
    assert a.per_frame_held_out_rms_px == b.per_frame_held_out_rms_px
    assert a.per_fold_held_out_rms_px != c.per_fold_held_out_rms_px
    with pytest.raises(ArmcalError, match="at least 2 folds"):
        cross_validate(problem, result, folds=1)
    with pytest.raises(ValueError):
        cross_validate(problem, result, folds=4, options=result.options, method="one-step")
