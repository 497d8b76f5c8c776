"""The pairing check before the solve (capture/workflows/pairing.py) on synthetic scenes of both
setups: correct pairs pass (also on an arm with kinematic errors), shuffled and shifted poses
are an error naming the frames (and the shift), one replaced pose is a warning naming it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from armcal.capture.workflows.pairing import check_pairing, pairing_report
from armcal.capture.workflows.problem import SessionProblem
from armcal.core.errors import InputError
from armcal.solver.synthetic import SceneConfig, make_scene


class Warnings:
    def __init__(self):
        self.lines = []

    def warn(self, message: str) -> None:
        self.lines.append(message)


def _session_problem(setup: str, seed: int, poses=None, **config) -> SessionProblem:
    problem, _ = make_scene(seed, SceneConfig(setup=setup, n_poses=12, **config))
    if poses is not None:
        reported = poses([o.T_base_tcp for o in problem.observations])
        problem = dataclasses.replace(problem, observations=tuple(
            dataclasses.replace(o, T_base_tcp=T) for o, T in zip(problem.observations, reported)))
    return SessionProblem(problem, "session", (), {}, "")


SETUPS = ["eye-to-hand", "eye-in-hand"]


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_correct_pairs_agree(setup, seed):
    ui = Warnings()
    report = check_pairing(_session_problem(setup, seed), ui)
    assert report.disagreeing == () and ui.lines == []
    assert max(report.scores_deg.values()) < 0.5


@pytest.mark.parametrize("setup", SETUPS)
def test_an_arm_with_kinematic_errors_is_not_called_mispaired(setup):
    ui = Warnings()
    report = check_pairing(_session_problem(setup, 4, kinematic_error_mm=1.5), ui)
    assert report.disagreeing == () and ui.lines == []


@pytest.mark.parametrize("setup", SETUPS)
def test_shuffled_poses_are_an_error_naming_the_frames(setup):
    order = np.random.default_rng(7).permutation(12)
    sp = _session_problem(setup, 0, lambda Ts: [Ts[k] for k in order])
    with pytest.raises(InputError, match=r"frames detect the board well but disagree with their "
                                         r"robot poses .*shuffled.*; frames frame_000"):
        check_pairing(sp, Warnings(), "s")


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("rows,shift,word", [(1, -1, "before"), (-1, 1, "after")])
def test_shifted_poses_are_named_as_a_shift(setup, rows, shift, word):
    # rows=1: each row holds the next image's pose, so an image's own pose is a row before
    sp = _session_problem(setup, 1, lambda Ts: Ts[rows:] + Ts[:rows])
    assert pairing_report(sp).shift == shift
    with pytest.raises(InputError, match=f"shifted by one row: each image's pose is in the row "
                                         f"{word} its own"):
        check_pairing(sp, Warnings(), "s")


@pytest.mark.parametrize("setup", SETUPS)
def test_one_replaced_pose_is_a_warning_naming_it(setup):
    sp = _session_problem(setup, 2, lambda Ts: Ts[:5] + [Ts[9]] + Ts[6:])
    ui = Warnings()
    report = check_pairing(sp, ui)
    assert report.disagreeing == ("frame_005",)
    assert len(ui.lines) == 1 and ui.lines[0].startswith("frame frame_005 detects the board well")


def test_pairwise_angles_are_the_scalar_formula_vectorised():
    """The (n, n) angle matrix (in blocks of rows) against rotation_angle_between pair by
    pair, over more frames than one block, with a pair a nanoradian apart."""
    from scipy.spatial.transform import Rotation

    from armcal.capture.workflows.pairing import ANGLE_BLOCK, _angles
    from armcal.core.transforms import make_T, rotation_angle_between

    Ts = [make_T(R, np.zeros(3)) for R in Rotation.random(ANGLE_BLOCK + 20,
                                                          random_state=2).as_matrix()]
    Ts.append(Ts[0] @ make_T(Rotation.from_rotvec([1e-9, 0, 0]).as_matrix(), np.zeros(3)))
    A = _angles(Ts)
    for i, j in [(0, len(Ts) - 1), (3, 140), (140, 3), (5, 5), (ANGLE_BLOCK, 1)]:
        expected = 0.0 if i == j else np.degrees(rotation_angle_between(Ts[i], Ts[j]))
        assert A[i, j] == pytest.approx(expected, abs=1e-12)
    assert np.allclose(A, A.T, atol=1e-12)
