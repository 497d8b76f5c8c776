"""Gross fits and the mistakes that explain them (armcal.solver.gross), on simulated cells with a
known truth: realistic ones (a UR10e with perturbed DH parameters, factory intrinsics and the
board a little off), so that the thresholds meet the errors real cells have."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from armcal.core.transforms import (
    T_from_quaternion,
    invert_T,
    quaternion_of,
    rotation_angle_between,
)
from armcal.solver.gross import (
    GROSS_ROTATION_FLOOR_DEG,
    GROSS_VIEW_DEG,
    assess,
    diagnose,
    misread_quaternion,
    reread_quaternion,
    setup_reading,
)
from armcal.solver.priors import FACTORY_INTRINSICS_PRIOR
from armcal.solver.problem import Observation, SolveOptions
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene

#: The workflow's default solve for given (factory) intrinsics.
DEFAULT = SolveOptions(refine_intrinsics=True, intrinsics_prior=FACTORY_INTRINSICS_PRIOR)


def realistic(setup: str, seed: int = 1, **changes) -> SceneConfig:
    """A realistic cell: 1.5 mm kinematic error, intrinsics 1 % off, square 1 % off."""
    base = dict(setup=setup, n_poses=15, kinematic_error_mm=1.5, focal_error=0.01,
                nominal_factor=1.01)
    return SceneConfig(**{**base, **changes})


def with_poses(problem, f):
    return dataclasses.replace(problem, observations=tuple(
        Observation(o.frame_id, f(o.T_base_tcp), o.corner_ids, o.corners_px)
        for o in problem.observations))


MISTAKES = {
    "other setup": lambda p: dataclasses.replace(p, setup=p.setup.other),
    "inverted poses": lambda p: with_poses(p, invert_T),
    "quaternions wxyz": lambda p: with_poses(p, lambda T: misread_quaternion(T, "wxyz")),
    "quaternions xyzw": lambda p: with_poses(p, lambda T: misread_quaternion(T, "xyzw")),
}


@pytest.mark.parametrize("really", ["wxyz", "xyzw"])
def test_reread_undoes_the_misread_and_keeps_the_translation(really):
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = rng.normal(size=4)
        T = T_from_quaternion(q / np.linalg.norm(q), rng.normal(size=3))
        bad = misread_quaternion(T, really)
        np.testing.assert_allclose(bad[:3, 3], T[:3, 3])            # translation unaffected
        np.testing.assert_allclose(reread_quaternion(bad, really), T, atol=1e-12)
    # the stored rotation of w-first numbers read as x-first: (x, y, z, w) = (w, x, y, z)
    T = T_from_quaternion([0.1, 0.2, 0.3, np.sqrt(1 - 0.14)], [0, 0, 0])
    q = quaternion_of(misread_quaternion(T, "wxyz"))
    np.testing.assert_allclose(np.abs(q), np.abs([np.sqrt(1 - 0.14), 0.1, 0.2, 0.3]))


def test_a_misread_quaternion_keeps_every_pairwise_angle():
    """Why neither the pairing check nor the closed forms' residual notice it: permuting a
    quaternion's components keeps the dot product of any two."""
    problem, _ = make_scene(2, realistic("eye-to-hand"))
    bad = MISTAKES["quaternions wxyz"](problem)
    T, B = [o.T_base_tcp for o in problem.observations], [o.T_base_tcp for o in bad.observations]
    for i, j in [(0, 1), (2, 7), (3, 11)]:
        assert rotation_angle_between(B[i], B[j]) == pytest.approx(
            rotation_angle_between(T[i], T[j]), abs=1e-9)
    assert rotation_angle_between(B[0], T[0]) > 0.1  # but each rotation is another


@pytest.mark.parametrize("setup", ["eye-to-hand", "eye-in-hand"])
@pytest.mark.parametrize("mistake", list(MISTAKES))
def test_each_mistake_is_gross_and_its_alternative_fits(setup, mistake):
    problem, _ = make_scene(1, realistic(setup))
    bad = MISTAKES[mistake](problem)
    fit = solve(bad, DEFAULT)
    d = diagnose(bad, fit)
    assert d.grossness.gross, d.grossness
    # measured: median corrections 11-50 deg here, far beyond the 2 deg limit
    assert d.grossness.rotation_median_deg > 3 * GROSS_ROTATION_FLOOR_DEG
    alt = d.fitting
    assert alt is not None, d.alternatives
    expected_inverted = mistake in ("other setup", "inverted poses")
    expected_q = mistake.split()[1] if mistake.startswith("quaternions") else None
    assert (alt.inverted, alt.quaternion) == (expected_inverted, expected_q)
    # the right reading fits like the correct data: plain solve of the correct problem
    correct = solve(problem, SolveOptions(cost="plain")).residuals.rms_px
    assert alt.rms_px == pytest.approx(correct, rel=0.05)
    assert alt.rms_px * 20 < d.given_rms_px   # measured 38-145x
    if expected_inverted:
        # the geometry tells the two readings of the inverse chain apart
        true_setup = problem.setup
        assert setup_reading(bad.setup, alt) is true_setup


def _realistic_cells():
    """Seeded realistic cells like bench/bench_realistic.py's (both setups, 12-30 frames,
    0.5-3 mm kinematic error, focal 0-1.5 % off, square 0-3 % off), and three harder ones:
    5 mm of kinematic error (beyond an uncalibrated UR's worst), two frames 20 mm off, and
    8 frames with tilts within 15 deg."""
    rng = np.random.default_rng(700)
    for k in range(10):
        yield 700 + k, SceneConfig(setup=("eye-to-hand", "eye-in-hand")[k % 2],
                                   n_poses=int(rng.integers(12, 31)),
                                   nominal_factor=1 + rng.uniform(-0.03, 0.03),
                                   kinematic_error_mm=rng.uniform(0.5, 3.0),
                                   focal_error=rng.uniform(-0.015, 0.015))
    yield 720, realistic("eye-in-hand", kinematic_error_mm=5.0)
    yield 721, realistic("eye-to-hand", n_poses=20, n_outlier_frames=2)
    yield 722, realistic("eye-in-hand", n_poses=8, max_tilt_deg=15.0)


@pytest.mark.parametrize("seed,config", list(_realistic_cells()))
def test_no_false_alarm_on_correct_realistic_cells(seed, config):
    problem, _ = make_scene(seed, config)
    fit = solve(problem, DEFAULT)
    g = assess(fit)
    assert not g.gross, g.reasons
    assert not g.suspect
    # margin, not just a pass: correct cells measured at most 0.11 deg median correction,
    # 1.5 corner sigmas in sample and 0.2 deg of view; a quarter of each limit is demanded
    assert g.rotation_median_deg < g.rotation_limit_deg / 4
    assert g.translation_median_mm < g.translation_limit_mm / 4
    assert g.rms_px < g.fit_limit_px / 4
    assert g.view_deg < GROSS_VIEW_DEG / 4
    assert diagnose(problem, fit).alternatives == ()   # nothing tried, no time spent


def test_limits_follow_the_arm_class():
    problem, _ = make_scene(1, realistic("eye-to-hand"))
    fit = solve(problem, DEFAULT)
    ur = assess(fit)
    cobot = assess(dataclasses.replace(fit, options=dataclasses.replace(
        fit.options, robot_model="cobot")))
    assert ur.rotation_limit_deg == pytest.approx(2.0)      # floor: 20 x 0.05 deg is 1 deg
    assert cobot.rotation_limit_deg == pytest.approx(3.0)   # 20 x 0.15 deg
    assert cobot.translation_limit_mm == pytest.approx(40.0)  # 20 x 2 mm


def test_a_fit_with_the_poses_exact_is_judged_by_its_alternatives():
    """A plain fit has no corrections to judge; its view angle makes it suspect, and the
    alternative that fits names the mistake."""
    problem, _ = make_scene(1, realistic("eye-to-hand"))
    bad = MISTAKES["quaternions xyzw"](problem)
    fit = solve(bad, SolveOptions(cost="plain"))
    d = diagnose(bad, fit)
    assert not d.grossness.corrected and d.grossness.suspect
    assert d.fitting is not None and d.fitting.quaternion == "xyzw"
