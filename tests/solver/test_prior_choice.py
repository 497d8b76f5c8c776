"""What the frames cannot fix stays at its prior (armcal.solver.prior_choice), on scenes with a
known truth: held where the frames add nothing, refined where they do, a pull never used."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.solver.analysis import verdict_of
from armcal.solver.prior_choice import PULL_SIGMAS, hold_or_refine
from armcal.solver.priors import FACTORY_INTRINSICS_PRIOR
from armcal.solver.problem import SolveOptions
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene
from armcal.solver.uncertainty import jacobian_uncertainty

GIVEN = SolveOptions(refine_intrinsics=True, intrinsics_prior=FACTORY_INTRINSICS_PRIOR)


def _camera_error_mm(fit, truth) -> float:
    d = fit.hand_eye.T_mount_camera[:3, 3] - truth.hand_eye.T_mount_camera[:3, 3]
    return float(np.linalg.norm(d) * 1e3)


def _camera_sd_mm(fit) -> float:
    unc = jacobian_uncertainty(fit, n_monte_carlo=50)
    return float(np.linalg.norm(unc.transforms[fit.setup.camera_transform].translation_std_mm))


def _decision(choice, quantity):
    return next(d for d in choice.decisions if d.quantity == quantity)


@pytest.mark.parametrize("seed", [3, 4])
def test_exact_given_intrinsics_are_held_when_refining_them_predicts_nothing_better(seed):
    problem, truth = make_scene(seed, SceneConfig(n_poses=20, robot_sigma_translation_m=5e-5))
    free = solve(problem, GIVEN)
    choice = hold_or_refine(problem, free, folds=5, seed=0)
    intr = _decision(choice, "intrinsics")
    assert intr.decision == "held", intr.reason
    assert not choice.fit.intrinsics_refined
    np.testing.assert_array_equal(choice.fit.hand_eye.intrinsics.K, problem.intrinsics.K)
    # held, the answer is not worse than the free one, and its bars contain the truth
    err = _camera_error_mm(choice.fit, truth)
    assert err <= _camera_error_mm(free, truth) + 0.05
    assert err <= 2 * _camera_sd_mm(choice.fit)
    assert verdict_of(choice.decisions).status == "ok"


def test_a_board_printed_off_scale_is_refined_where_the_frames_pin_it():
    # 2.5 % off against a 1 % tolerance: a pull of 2.5 prior sigmas, within PULL_SIGMAS; 25
    # frames with wide translations pin the scale and predict held-out frames much better
    problem, truth = make_scene(7, SceneConfig(n_poses=25, nominal_factor=1 / 1.025))
    free = solve(problem, SolveOptions())
    choice = hold_or_refine(problem, free, folds=5, seed=0)
    square = _decision(choice, "square size")
    assert square.decision == "refined", square.reason
    assert square.pull_sigmas < PULL_SIGMAS and square.posterior_over_prior < 0.5
    assert square.held_out_gain_px > 2 * square.held_out_gain_noise_px
    assert choice.fit.hand_eye.square_size == pytest.approx(truth.hand_eye.square_size, rel=2e-3)
    assert _camera_error_mm(choice.fit, truth) <= 2 * _camera_sd_mm(choice.fit)


def test_a_pull_beyond_three_prior_sigmas_is_held_and_named():
    # the nominal size 10 % off against a 1 % tolerance
    problem, truth = make_scene(8, SceneConfig(n_poses=20, nominal_factor=1 / 1.10))
    free = solve(problem, SolveOptions())
    choice = hold_or_refine(problem, free, folds=5, seed=0)
    square = _decision(choice, "square size")
    assert square.decision == "held" and square.pulled
    assert choice.fit.square_size_fixed
    assert choice.fit.hand_eye.square_size == problem.board.square_size
    # the other answer is named with the camera shift between the two
    assert square.camera_shift_mm > 10 and f"{square.camera_shift_mm:.1f} mm" in square.reason
    verdict = verdict_of(choice.decisions)
    assert verdict.status == "needs attention" and "square size" in verdict.reasons[0]


def test_a_group_the_frames_cannot_improve_on_keeps_the_prior_and_its_spread():
    # a board measured with calipers (0.01 %): the frames cannot narrow its prior
    problem, truth = make_scene(11, SceneConfig(n_poses=12))
    free = solve(problem, SolveOptions(square_size_tolerance=1e-4))
    choice = hold_or_refine(problem, free, folds=5, seed=0)
    square = _decision(choice, "square size")
    assert square.decision == "held" and square.posterior_over_prior >= 0.5, square.reason
    assert "do not determine" in square.reason
    # the held answer's bars carry the prior's part of the free fit's bars
    assert choice.fit.choice_covariance is not None
    assert _camera_sd_mm(choice.fit) == pytest.approx(_camera_sd_mm(free), rel=0.05)
    assert _camera_error_mm(choice.fit, truth) <= 2 * _camera_sd_mm(choice.fit)


def test_narrow_tilts_are_named_with_the_remedy():
    from armcal.solver.analysis import analyse

    def tilt_findings(max_tilt_deg):
        problem, _ = make_scene(12, SceneConfig(n_poses=12, max_tilt_deg=max_tilt_deg))
        fit = solve(problem, SolveOptions())
        return [f for f in analyse(problem, fit).findings if "tilts seen from the camera" in f]

    narrow = tilt_findings(6.0)
    assert narrow and "30 deg or more" in narrow[0]
    assert tilt_findings(35.0) == []
