"""The calibration file's new keys: frame names, TCP offset, roll-pitch-yaw, the transforms
under the cell's names; read back exactly, hand edits refused, bad names named."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from armcal.capture.store.calibration_file import CalibrationFile
from armcal.capture.store.calibration_frames import (
    REP103,
    FrameNames,
    TcpOffsetRecord,
    parse_link_to_optical,
    tcp_offset_from_frames,
)
from armcal.capture.store.yaml_io import dump_yaml
from armcal.core.errors import InputError
from armcal.core.frames import Setup

from .test_formats import NAMES, TCP_OFFSET, calibration


def _roundtrip(cal: CalibrationFile) -> dict:
    """The mapping of ``cal`` as the file says it (as ``armcal solve`` writes it),
    checked to be read back and written again unchanged."""
    cal = CalibrationFile.from_dict(cal.to_dict(), "x")
    data = yaml.safe_load(dump_yaml(cal.to_dict()))
    again = yaml.safe_load(dump_yaml(CalibrationFile.from_dict(data, "x").to_dict()))
    assert again == data
    return data


def test_new_keys_round_trip_both_ways():
    names = dataclasses.replace(NAMES, link_to_optical=parse_link_to_optical(
        "0.01 0.02 0.03 -1.5 0.1 -1.6", "t"))
    cal = calibration(Setup.EYE_IN_HAND, names, TCP_OFFSET)
    data = _roundtrip(cal)
    back = CalibrationFile.from_dict(data, "x")
    assert back.frame_names.camera_optical == "cam_optical"
    np.testing.assert_allclose(back.frame_names.link_to_optical.T_link_optical,
                               names.link_to_optical.T_link_optical, atol=1e-9)
    np.testing.assert_allclose(back.tcp_offset.ur_pose, TCP_OFFSET, atol=1e-9)
    assert list(data["ros_transforms"])[0] == "T_flange_camera_link"
    assert data["T_tcp_camera"]["parent_frame"] == "ur_tcp"
    assert data["T_tcp_camera"]["child_frame"] == "cam_optical"
    assert "fixed-axis XYZ" in data["conventions"]["rpy_rad"]
    rep = _roundtrip(calibration(Setup.EYE_TO_HAND,
                                 dataclasses.replace(NAMES, link_to_optical=REP103)))
    assert CalibrationFile.from_dict(rep, "x").frame_names.link_to_optical == REP103


def test_a_hand_edited_rpy_is_refused():
    data = _roundtrip(calibration(Setup.EYE_TO_HAND))
    data["T_base_camera"]["rpy_rad"][2] += 0.01
    with pytest.raises(InputError, match=r"'T_base_camera.rpy_rad' .* disagrees"):
        CalibrationFile.from_dict(data, "cal.yaml")


def test_a_bad_frame_name_in_the_file_is_named():
    data = _roundtrip(calibration(Setup.EYE_TO_HAND))
    data["frame_names"]["base"] = "/base"
    with pytest.raises(InputError, match=r"'frame_names.base' must be a ROS frame name"):
        CalibrationFile.from_dict(data, "cal.yaml")


def test_tcp_offset_from_frame_records():
    class F:
        def __init__(self, offset):
            self.tcp_offset = offset
    known = tcp_offset_from_frames([F(TCP_OFFSET), F(TCP_OFFSET.copy())])
    np.testing.assert_array_equal(known.ur_pose, TCP_OFFSET)
    assert tcp_offset_from_frames([F(None), F(None)]).ur_pose is None
    assert "only 1 of 2" in tcp_offset_from_frames([F(TCP_OFFSET), F(None)]).source
    changed = tcp_offset_from_frames([F(TCP_OFFSET), F(TCP_OFFSET + 0.001)])
    assert changed.ur_pose is None and "changed" in changed.source
    assert TcpOffsetRecord(None, "a") == TcpOffsetRecord(None, "a")


def test_cell_config_frame_names_and_errors():
    from armcal.capture.store.cell_config import builtin_config_path, cell_config_from_dict

    base = yaml.safe_load(builtin_config_path().read_text())
    folder = builtin_config_path().parent
    base["frame_names"] = {"camera_optical": "cam_color_optical_frame",
                           "camera_link_to_optical": [0, 0.015, 0, -1.5708, 0, -1.5708]}
    names = cell_config_from_dict(base, "c.yaml", folder).frame_names.frame_names(FrameNames())
    assert names.camera_optical == "cam_color_optical_frame" and names.base == "base"
    np.testing.assert_allclose(names.link_to_optical.T_link_optical[:3, 3], [0, 0.015, 0])
    for section, message in (({"base": "1base"}, "'frame_names.base' must be a ROS frame"),
                             ({"camera_link_to_optical": "rep"},
                              "'frame_names.camera_link_to_optical' must be 'rep103'"),
                             ({"optical": "x"}, "unknown key 'frame_names.optical'")):
        base["frame_names"] = section
        with pytest.raises(InputError, match=message):
            cell_config_from_dict(base, "c.yaml", folder)
    base["frame_names"] = None
    base["validation"] = {"drift_mm": -1}
    with pytest.raises(InputError, match="'validation.drift_mm'"):
        cell_config_from_dict(base, "c.yaml", folder)
