"""The calibration file: the typed reader exactly inverts the writer, both ways, and a file that
contradicts itself or lacks a contract key is refused naming the key."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from armcal.capture.store.calibration_file import (
    CalibrationFile,
    load_calibration,
    save_calibration,
)
from armcal.capture.store.yaml_io import dump_yaml
from armcal.capture.workflows.offline import SolveRequest, solve_session
from armcal.core.errors import InputError
from armcal.core.frames import Setup
from armcal.core.schema import encode


@pytest.fixture(scope="module")
def solved(rendered_session):
    return solve_session(rendered_session, SolveRequest(n_bootstrap=8, folds=3))


def test_writer_then_reader_gives_the_same_record(solved, tmp_path):
    cal = solved.calibration
    path = tmp_path / "calibration.yaml"
    save_calibration(path, cal)
    back = load_calibration(path)
    assert back.path == path
    # the same file, section by section
    assert dump_yaml(back.to_dict()) == dump_yaml(cal.to_dict())
    assert back.hand_eye.setup is Setup.EYE_TO_HAND
    # the record holds the solver's numbers; the file the matrix to 12 decimals
    np.testing.assert_allclose(back.hand_eye.T_mount_camera, cal.hand_eye.T_mount_camera,
                               rtol=0, atol=5e-13)
    assert back.frames == cal.frames
    for section in ("solver", "residuals", "cross_validation", "robot_error"):
        assert encode(getattr(back, section)) == encode(getattr(cal, section)), section
    assert back.uncertainty.method == "bootstrap" and back.uncertainty_jacobian is not None


def test_reader_then_writer_gives_the_same_mapping(solved):
    data = yaml.safe_load(dump_yaml(solved.calibration.to_dict()))
    again = yaml.safe_load(dump_yaml(CalibrationFile.from_dict(data).to_dict()))
    assert again == data


def test_a_field_of_a_section_is_a_key_of_the_file(solved, tmp_path):
    """Adding a number to the file is declaring it on the solver's type: ``p95_px`` was added
    as one field of ``Residuals`` and the line that computes it."""
    fit = solved.fit
    path = tmp_path / "calibration.yaml"
    save_calibration(path, solved.calibration)
    written = yaml.safe_load(path.read_text())["residuals"]
    assert written["p95_px"] == round(fit.residuals.p95_px, 5)
    assert fit.residuals.rms_px / 2 < fit.residuals.p95_px < 4 * fit.residuals.rms_px
    assert load_calibration(path).residuals.p95_px == written["p95_px"]


def test_the_file_holds_the_solvers_numbers(solved):
    cal, result = solved.calibration, solved.fit
    np.testing.assert_allclose(cal.hand_eye.T_mount_camera, result.hand_eye.T_mount_camera,
                               atol=1e-12)
    assert cal.hand_eye.square_size == pytest.approx(result.hand_eye.square_size, abs=1e-9)
    assert cal.frames.used == result.used_frames
    assert cal.residuals == result.residuals


def _mapping(solved):
    return yaml.safe_load(dump_yaml(solved.calibration.to_dict()))


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["T_base_camera"]["translation_m"].__setitem__(0, 9.0),
     r"'T_base_camera.translation_m' .* disagrees with 'T_base_camera.matrix'"),
    (lambda d: d["T_tcp_board"].__setitem__("quaternion_xyzw", [0, 0, 0, 1]),
     r"'T_tcp_board.quaternion_xyzw' .* disagrees"),
    (lambda d: d.pop("T_tcp_board"), r"missing key 'T_tcp_board'"),
    (lambda d: d.__setitem__("square_size", "big"), r"'square_size' must be a finite number"),
    (lambda d: d["residuals"].__setitem__("rms_px", None), r"'residuals.rms_px'"),
    (lambda d: d["frames"].__setitem__("used", "f0001"), r"'frames.used' must be a list"),
    (lambda d: d["uncertainty"]["T_base_camera"].__setitem__("translation_std_mm", [1, 2]),
     r"'uncertainty.T_base_camera.translation_std_mm' must be finite numbers of shape \(3,\)"),
    (lambda d: d.__setitem__("format", "other-tool"), r"not an armcal calibration"),
    (lambda d: d["verdict"].__setitem__("status", "fine"),
     r"'verdict.status' must be one of ok, needs attention, got 'fine'"),
    (lambda d: d["prior_decisions"][0].__setitem__("decision", "maybe"),
     r"'prior_decisions\[0\].decision' must be one of held, refined"),
])
def test_bad_files_name_the_key(solved, edit, message):
    data = _mapping(solved)
    edit(data)
    with pytest.raises(InputError, match=message):
        CalibrationFile.from_dict(data, "cal.yaml")


def test_the_contracts_minimal_file_is_read(solved):
    """docs/design.md "Calibration file": setup, transforms, square_size, intrinsics suffice."""
    full = _mapping(solved)
    minimal = {k: full[k] for k in ("setup", "T_base_camera", "T_tcp_board", "square_size",
                                    "intrinsics")}
    minimal["T_base_camera"] = {"matrix": full["T_base_camera"]["matrix"]}
    cal = CalibrationFile.from_dict(minimal, "minimal.yaml")
    np.testing.assert_allclose(cal.hand_eye.T_mount_camera,  # written to 12 decimals
                               solved.calibration.hand_eye.T_mount_camera, rtol=0, atol=5e-13)
    assert cal.frames.used == () and cal.uncertainty is None
