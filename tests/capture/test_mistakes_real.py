"""Gross mistakes on the real datasets beside the repository (../shared/datasets): imported,
detected and solved as the solve workflow does by default, then each mistake applied to the
problem (the other setup, the poses inverted, w-first quaternions read as x-first) and
check_gross asked. As they are, both sets pass with a wide margin; with each mistake, exit 2
names it. The sets are solved once per module (a KUKA mistake's default solve takes 10-15 s).
"""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import pytest

from armcal.capture.workflows.detection import detect_with_progress, load_session_checked
from armcal.capture.workflows.mistakes import check_gross
from armcal.capture.workflows.offline import SolveRequest, import_images
from armcal.capture.workflows.problem import build_problem
from armcal.capture.workflows.ui import SilentUI
from armcal.core.errors import InputError
from armcal.core.transforms import invert_T
from armcal.solver.gross import GROSS_VIEW_DEG, misread_quaternion
from armcal.solver.problem import Observation
from armcal.solver.refine import solve

ROOT = Path(__file__).resolve().parents[2]
DATASETS = ROOT.parent / "shared" / "datasets"
KUKA = DATASETS / "ali2019_kuka2_eye_in_hand"
ABB = DATASETS / "rct_abb_charuco_eye_to_hand"

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not (KUKA.is_dir() and ABB.is_dir()),
                                 reason=f"the shared datasets are not present at {DATASETS}")]


def _bench():
    spec = importlib.util.spec_from_file_location("real_datasets",
                                                  ROOT / "bench" / "real_datasets.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def problems(tmp_path_factory):
    """{"kuka": (problem, options), "abb": ...}: the sessions' problems and default options."""
    work = tmp_path_factory.mktemp("real")
    board = work / "kuka_board.yaml"
    board.write_text("type: checkerboard\ninner_corners: [24, 17]\nsquare_size: 0.015\n")
    import_images(KUKA / "images", KUKA / "RobotPosesVec.txt", board, work / "kuka",
                  setup="eye-in-hand")
    files = _bench().prepare_abb(work)
    import_images(ABB / "images", files["poses"], files["board"], work / "abb",
                  intrinsics_file=files["intrinsics"])
    out = {}
    for name in ("kuka", "abb"):
        session = load_session_checked(work / name, SilentUI())
        sp = build_problem(session, detect_with_progress(session, SilentUI()))
        out[name] = (sp.problem, SolveRequest().options(sp.intrinsics_source == "estimated"))
    return out


def with_poses(problem, f):
    return dataclasses.replace(problem, observations=tuple(
        Observation(o.frame_id, f(o.T_base_tcp), o.corner_ids, o.corners_px)
        for o in problem.observations))


@pytest.mark.parametrize("name", ["kuka", "abb"])
def test_the_sets_as_they_are_are_not_gross(problems, name):
    problem, options = problems[name]
    g = check_gross(problem, solve(problem, options), name).grossness
    # measured: median corrections 0.049 (KUKA) and 0.014 deg (ABB) against a 2 deg limit;
    # 1.5 and 1.0 corner sigmas in sample against 20; 0.09 and 0.05 deg of view against 3
    assert not g.gross and not g.suspect
    assert g.rotation_median_deg < g.rotation_limit_deg / 10
    assert g.rms_px < g.fit_limit_px / 10
    assert g.view_deg < GROSS_VIEW_DEG / 10


MISTAKES = {
    "setup": (lambda p: dataclasses.replace(p, setup=p.setup.other), None),
    "inverted": (lambda p: with_poses(p, invert_T), "the poses fit as T_tcp_base (inverted)"),
    "quaternion": (lambda p: with_poses(p, lambda T: misread_quaternion(T, "wxyz")),
                   "--quaternion-order wxyz"),
}


@pytest.mark.parametrize("name", ["kuka", "abb"])
@pytest.mark.parametrize("mistake", list(MISTAKES))
def test_each_mistake_exits_2_naming_it(problems, name, mistake):
    problem, options = problems[name]
    make, expected = MISTAKES[mistake]
    bad = make(problem)
    with pytest.raises(InputError) as info:
        check_gross(bad, solve(bad, options), name)
    message = str(info.value)
    if mistake == "setup":   # the session says the other setup; the frames fit the true one
        expected = (f"these frames fit {problem.setup} at", f"the session says {bad.setup}",
                    f"import again with --setup {problem.setup}")
    for text in (expected,) if isinstance(expected, str) else expected:
        assert text in message, message
    assert InputError.exit_code == 2
