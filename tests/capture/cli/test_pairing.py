"""The pairing check before the solve (capture/workflows/pairing.py) on synthetic scenes of both
setups: correct pairs pass (also on an arm with kinematic errors), shuffled and shifted poses
are an error naming the frames (and the shift) and both checks' numbers, one replaced pose is a
warning naming it; intrinsics far off (which tilt every PnP board pose) are not taken for
shuffled poses: the joint fit decides."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from armcal.capture.workflows.pairing import check_pairing, joint_fit, pairing_report
from armcal.capture.workflows.problem import SessionProblem
from armcal.core.errors import InputError
from armcal.solver.camera_model import Intrinsics
from armcal.solver.synthetic import SceneConfig, make_scene


class Warnings:
    def __init__(self):
        self.lines = []

    def warn(self, message: str) -> None:
        self.lines.append(message)


def _session_problem(setup: str, seed: int, poses=None, focal_factor: float = 1.0,
                     **config) -> SessionProblem:
    """The scene's problem, its reported poses passed through ``poses`` and the focal lengths
    handed to the check scaled by ``focal_factor`` (the images keep the true camera)."""
    problem, _ = make_scene(seed, SceneConfig(setup=setup, n_poses=12, **config))
    if focal_factor != 1.0:
        i = problem.intrinsics
        K = i.K.copy()
        K[0, 0] *= focal_factor
        K[1, 1] *= focal_factor
        problem = dataclasses.replace(problem, intrinsics=Intrinsics(i.width, i.height, K, i.dist))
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
                                         r"robot poses .*shuffled.*; frames frame_000") as err:
        check_pairing(sp, Warnings(), "s")
    # the evidence: the rotation check's worst disagreement and the joint fit's RMS (measured
    # 186-203 px on these scenes; the limit is 5 % of the board's ~500-650 px)
    m = re.search(r"differs from the robot's by up to ([\d.]+) deg.*a joint fit with the poses "
                  r"as given leaves ([\d.]+) px RMS.* where correct pairs fit within ([\d.]+) px",
                  str(err.value))
    assert m, str(err.value)
    assert float(m[1]) > 10 and float(m[2]) > 4 * float(m[3])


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
    assert report.joint is None  # a few frames: the joint fit is not asked
    assert len(ui.lines) == 1 and ui.lines[0].startswith("frame frame_005 detects the board well")


# (setup, seed, focal factor): scenes where PnP with that focal length makes most frames
# disagree (9, 11 and 11 of 12), as the method's example did with an estimate stopped at fx
# 1058 px where 581 px is right (factor 1.8)
WRONG_FOCAL = [("eye-to-hand", 0, 1.8), ("eye-in-hand", 2, 1.8), ("eye-in-hand", 2, 0.7)]


@pytest.mark.parametrize("setup,seed,factor", WRONG_FOCAL)
def test_far_off_intrinsics_are_not_taken_for_shuffled_poses(setup, seed, factor):
    sp = _session_problem(setup, seed, focal_factor=factor)
    report = pairing_report(sp)
    n = len(report.scores_deg)
    assert len(report.disagreeing) >= (n + 1) // 2  # the rotations alone would refuse
    ui = Warnings()
    checked = check_pairing(sp, ui, "s")
    joint = checked.joint
    # the joint fit with the intrinsics refined explains the frames as if the focal length
    # were right (measured 0.25-0.33 px: the scenes' corner noise), its fx back at the truth
    truth = make_scene(seed, SceneConfig(setup=setup, n_poses=12))[0].intrinsics.K[0, 0]
    assert joint.fits and joint.how == "intrinsics refined" and joint.rms_px < 0.5
    assert joint.fx_px == pytest.approx(truth, rel=0.01)
    assert len(ui.lines) == 1
    assert ui.lines[0].startswith(f"pairing check: by the PnP board rotations "
                                  f"{len(report.disagreeing)} of {n} frames")
    assert f"{joint.rms_px:.2f} px RMS" in ui.lines[0]
    assert f"fx {sp.problem.intrinsics.K[0, 0]:.1f} px" in ui.lines[0]


@pytest.mark.parametrize("setup,seed,factor", WRONG_FOCAL[:2])
def test_shuffled_poses_with_far_off_intrinsics_are_still_an_error(setup, seed, factor):
    order = np.random.default_rng(7).permutation(12)
    sp = _session_problem(setup, seed, lambda Ts: [Ts[k] for k in order], focal_factor=factor)
    with pytest.raises(InputError, match=r"a joint fit with the poses as given leaves "
                                         r"[\d.]+ px RMS .*shuffled"):
        check_pairing(sp, Warnings(), "s")


def test_joint_fit_limit_scales_with_the_board_in_the_image():
    sp = _session_problem("eye-to-hand", 0)
    joint = joint_fit(sp.problem)
    assert joint.fits and joint.rms_px < 0.5 and joint.failures == ()
    assert joint.limit_px == pytest.approx(0.05 * joint.board_px)
    assert 300 < joint.board_px < 800  # a 9x6 board of 25 mm, 1280x720, ~0.6 m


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
