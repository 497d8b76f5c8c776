"""A calibration file written by the last release (commit 2cdd1e6, ``armcal demo --bootstrap
20``, checked in as it was written) still loads, says the same numbers, and is written again
with every key it had, but the ones named here as written once elsewhere now; and a file
written today carries every key of the file contract (docs/design.md, "Calibration file")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from armcal.capture.store.calibration_file import load_calibration
from armcal.capture.store.yaml_io import dump_yaml
from armcal.core.frames import Setup

OLD = Path(__file__).parent / "data" / "calibration_2cdd1e6.yaml"

#: Keys of the old release written once elsewhere now (each value written once, issue 21): the
#: arm's level is ``robot_error.translation_mm`` / ``rotation_deg``; its preset is
#: ``solver.options.robot_sigma_translation_m`` / ``robot_sigma_rotation_rad``.
DROPPED = {"solver.robot_sigma_translation_mm", "solver.robot_sigma_rotation_deg",
           "robot_error.preset_translation_mm", "robot_error.preset_rotation_deg"}

#: The contract's keys (shared design section 4.4 and docs/design.md's "and more" list).
CONTRACT = [
    "setup", "format", "format_version", "square_size", "square_size_fixed", "intrinsics",
    "intrinsics.image_width", "intrinsics.camera_matrix", "intrinsics.distortion_coefficients",
    "intrinsics_source", "frame_names", "ros_transforms", "tcp_offset", "conventions",
    "residuals.rms_px", "residuals.corner_sigma_px", "residuals.per_frame_rms_px",
    "residuals.rms_px_is", "residuals.n_corners_used", "residuals.n_corners_total",
    "residuals.rms_reported_poses_px", "cross_validation.held_out_rms_px",
    "cross_validation.in_sample_rms_px", "cross_validation.folds", "frames.used",
    "frames.rejected", "frames.not_detected", "frames.rejected_points",
    "robot_pose_corrections", "solver.converged", "solver.options", "solver.observability",
    "solver.moved_from_closed_form_start_mm", "solver.moved_from_closed_form_start_deg",
    "solver.robot_pose_model", "easy_handeye.parameters", "easy_handeye.transformation",
    "warnings", "inputs.session_id", "inputs.session_content_hash", "inputs.seed",
    "inputs.frames_seen", "square_size_prior.nominal_mm", "square_size_prior.tolerance",
    "square_size_prior.solved_mm", "square_size_prior.solved_minus_nominal_percent",
    "robot_error.model", "robot_error.estimated_from_frames", "robot_error.translation_mm",
    "robot_error.rotation_deg", "robot_error.floor_translation_mm",
    "robot_error.floor_rotation_deg", "robot_error.max_correction_mm",
    "uncertainty.method", "uncertainty.measures", "uncertainty.square_size_std_mm",
    "uncertainty_jacobian.method",
] + [f"{t}.{k}" for t in ("T_base_camera", "T_tcp_board")
     for k in ("matrix", "translation_m", "quaternion_xyzw", "rotation_vector_rad", "rpy_rad",
               "ur_pose", "ros_static_transform_publisher")] + [
    f"uncertainty.T_base_camera.{k}" for k in ("translation_std_mm", "rotation_std_deg",
                                                "axes", "matrix_std")]


def _leaves(data, prefix: str = "") -> dict:
    """Dotted key -> value of every leaf (lists are leaves)."""
    if not isinstance(data, dict):
        return {prefix: data}
    out = {}
    for k, v in data.items():
        out.update(_leaves(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def _has(data: dict, dotted: str) -> bool:
    for part in dotted.split("."):
        if not isinstance(data, dict) or part not in data:
            return False
        data = data[part]
    return True


def test_the_last_releases_file_loads_with_its_numbers():
    old = yaml.safe_load(OLD.read_text())
    cal = load_calibration(OLD)
    assert cal.setup is Setup.EYE_TO_HAND
    np.testing.assert_array_equal(cal.hand_eye.T_mount_camera, old["T_base_camera"]["matrix"])
    assert cal.hand_eye.square_size == old["square_size"]
    assert cal.uncertainty.method == "bootstrap" and cal.uncertainty.n_resamples == 20
    np.testing.assert_array_equal(cal.uncertainty.transforms["T_base_camera"].translation_std_mm,
                                  old["uncertainty"]["T_base_camera"]["translation_std_mm"])
    assert cal.uncertainty_jacobian.method == "jacobian"
    assert cal.residuals.rms_px == old["residuals"]["rms_px"]
    # the old file said it only in words
    assert cal.residuals.poses_corrected == ("as reported" not in old["residuals"]["rms_px_is"])
    assert len(cal.frames.used) == len(old["frames"]["used"]) == 30
    assert cal.robot_error.translation_mm == old["robot_error"]["translation_mm"]
    assert cal.cross_validation.folds == old["cross_validation"]["folds"]
    assert cal.solver.converged is True and cal.solver.options.cost == "robust"
    assert cal.solver.robot_pose_model.chosen == old["solver"]["robot_pose_model"]["chosen"]
    assert cal.square_size_prior.nominal_mm == old["square_size_prior"]["nominal_mm"]
    assert cal.warnings == tuple(old["warnings"])


def test_written_again_it_keeps_every_key_and_value_but_the_ones_moved():
    old = _leaves(yaml.safe_load(OLD.read_text()))
    new = _leaves(yaml.safe_load(dump_yaml(load_calibration(OLD).to_dict())))
    missing = set(old) - set(new)
    assert missing == DROPPED
    changed = {k for k in old.keys() & new.keys() if old[k] != new[k]}
    assert changed == set(), {k: (old[k], new[k]) for k in changed}


@pytest.fixture(scope="module")
def todays_file(rendered_session, tmp_path_factory):
    from armcal.capture.workflows.offline import SolveRequest, solve_session

    out = tmp_path_factory.mktemp("today") / "calibration.yaml"
    solve_session(rendered_session, SolveRequest(n_bootstrap=6, folds=3, out=out))
    return yaml.safe_load(out.read_text())


@pytest.mark.parametrize("key", CONTRACT)
def test_todays_file_has_every_contract_key(todays_file, key):
    assert _has(todays_file, key), key
