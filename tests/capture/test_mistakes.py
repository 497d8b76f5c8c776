"""check_gross (armcal.capture.workflows.mistakes): exit 2 naming the mistake and its fix, or
the evidence when no reading fits; a correct fit passes. Simulated realistic cells (kinematic
error 1.5 mm, factory intrinsics 1 % off) solved as the solve workflow does by default."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from armcal.capture.store.pose_files import read_poses
from armcal.capture.workflows.mistakes import check_gross
from armcal.core.errors import InputError
from armcal.core.transforms import T_from_quaternion, invert_T, quaternion_of
from armcal.solver.gross import misread_quaternion
from armcal.solver.priors import FACTORY_INTRINSICS_PRIOR
from armcal.solver.problem import Observation, SolveOptions
from armcal.solver.refine import solve
from armcal.solver.synthetic import SceneConfig, make_scene

DEFAULT = SolveOptions(refine_intrinsics=True, intrinsics_prior=FACTORY_INTRINSICS_PRIOR)


def scene(setup: str):
    return make_scene(3, SceneConfig(setup=setup, n_poses=14, kinematic_error_mm=1.5,
                                     focal_error=0.01, nominal_factor=1.01))[0]


def with_poses(problem, f):
    return dataclasses.replace(problem, observations=tuple(
        Observation(o.frame_id, f(o.T_base_tcp), o.corner_ids, o.corners_px)
        for o in problem.observations))


def refused(problem) -> str:
    fit = solve(problem, DEFAULT)
    with pytest.raises(InputError) as info:
        check_gross(problem, fit, "cell", str(problem.setup))
    message = str(info.value)
    assert "\n" not in message and message.startswith("cell: ")
    return message


def test_a_correct_fit_passes():
    problem = scene("eye-in-hand")
    diagnosis = check_gross(problem, solve(problem, DEFAULT), "cell", "eye-in-hand")
    assert not diagnosis.grossness.gross and diagnosis.alternatives == ()


def test_wrong_setup_names_the_right_one():
    problem = scene("eye-in-hand")
    message = refused(dataclasses.replace(problem, setup="eye-to-hand"))
    assert "these frames fit eye-in-hand at" in message
    assert "the session says eye-to-hand: import again with --setup eye-in-hand" in message


def test_inverted_poses_are_named():
    message = refused(with_poses(scene("eye-in-hand"), invert_T))
    assert "the poses fit as T_tcp_base (inverted)" in message
    assert "export T_base_tcp, or invert them" in message


def test_w_first_quaternions_under_an_x_first_header_are_named():
    message = refused(with_poses(scene("eye-to-hand"),
                                 lambda T: misread_quaternion(T, "wxyz")))
    assert "quaternions in w, x, y, z order (read as x, y, z, w)" in message
    assert "import again with --quaternion-order wxyz" in message


def test_shuffled_poses_are_gross_with_the_evidence():
    problem = scene("eye-to-hand")
    order = np.random.default_rng(0).permutation(len(problem.observations))
    shuffled = dataclasses.replace(problem, observations=tuple(
        Observation(o.frame_id, problem.observations[j].T_base_tcp, o.corner_ids, o.corners_px)
        for o, j in zip(problem.observations, order, strict=True)))
    message = refused(shuffled)
    assert "the fit is gross:" in message and "px RMS with the poses as reported" in message
    assert "where a 'ur' arm is off by about 0.05 deg / 1 mm" in message
    assert "neither the other setup, inverted poses nor the other quaternion order fits" \
        in message
    assert message.endswith("check the pairing of images and poses, the units and the "
                            "rotation convention")


def test_the_importer_misreads_quaternions_as_misread_quaternion_models(tmp_path):
    """The mistake the tests apply to a problem is the importer's: w-first numbers under an
    x-first CSV header are stored as misread_quaternion(T, 'wxyz')."""
    rng = np.random.default_rng(1)
    rows, truth = ["image,x,y,z,qx,qy,qz,qw"], []
    for k in range(3):
        q = rng.normal(size=4)
        T = T_from_quaternion(q / np.linalg.norm(q), rng.uniform(-0.5, 0.5, 3))
        x, y, z, w = quaternion_of(T)
        rows.append(",".join([f"{k}.png", *(f"{v:.15g}" for v in T[:3, 3]),
                              *(f"{v:.15g}" for v in (w, x, y, z))]))
        truth.append(T)
    path = tmp_path / "poses.csv"
    path.write_text("\n".join(rows) + "\n")
    for entry, T in zip(read_poses(path), truth, strict=True):
        np.testing.assert_allclose(entry.T_base_tcp, misread_quaternion(T, "wxyz"), atol=1e-12)
