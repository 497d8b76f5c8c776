"""Every ``armcal export`` format, read back by its consumer (the real xacro and urdf_parser_py,
or the re-implemented loaders of consumers.py), gives the calibration's transform to 1e-9, under
the frame names asked for, for both setups, with and without the TCP offset and the camera's
link-to-optical convention."""

from __future__ import annotations

import dataclasses
import re
import sys
import types

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from armcal.capture.export import FORMATS, ExportInput, export
from armcal.capture.store.calibration_file import CalibrationFile
from armcal.capture.store.calibration_frames import (
    FrameNames,
    TcpOffsetRecord,
    parse_link_to_optical,
    rpy_of,
)
from armcal.core.frames import Setup
from armcal.solver.camera_model import Intrinsics
from armcal.solver.intrinsics import intrinsics_to_dict

from .consumers import (
    command_lines,
    easy_handeye2_load,
    easy_handeye_filename,
    easy_handeye_load,
    ros1_static_transform_publisher,
    ros2_static_transform_publisher,
    tf2_set_rpy,
)

TOL = 1e-9
INTRINSICS = Intrinsics(1280, 720, np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]]),
                        np.zeros(5))
#: a 50 mm TCP offset along the flange's z, turned 10 deg about z (UR pose)
TCP_OFFSET = np.array([0.0, 0.0, 0.05, 0.0, 0.0, np.radians(10)])
NAMES = FrameNames(base="ur_base", flange="ur_tool0", tcp="ur_tcp", camera_link="cam_link",
                   camera_optical="cam_optical", board="charuco")


def _T(rotvec, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def rep103() -> np.ndarray:
    """The optical frame in the link frame, as ROS users write it: ``0 0 0 -pi/2 0 -pi/2``
    (x y z yaw pitch roll), i.e. setRPY(-pi/2, 0, -pi/2)."""
    T = np.eye(4)
    q = tf2_set_rpy(-np.pi / 2, 0.0, -np.pi / 2)
    T[:3, :3] = Rotation.from_quat(q).as_matrix()
    return T


def calibration(setup: Setup, names=NAMES, tcp_offset=None, warnings=()) -> CalibrationFile:
    T_cam = _T([0.3, -2.1, 0.7], [1.2501234567, 0.55, 0.95])
    T_board = _T([3.0, 0.1, -0.05], [-0.097, 0.065, 0.009])
    data = {"setup": setup.value, setup.camera_transform: {"matrix": T_cam.tolist()},
            setup.board_transform: {"matrix": T_board.tolist()}, "square_size": 0.025,
            "intrinsics": intrinsics_to_dict(INTRINSICS)}
    cal = CalibrationFile.from_dict(data, "cal.yaml")
    offset = None if tcp_offset is None else TcpOffsetRecord(np.asarray(tcp_offset), "test")
    from armcal.capture.store.calibration_file import SolverReport
    from armcal.solver.fit import Convergence, Residuals

    # a solved file's residuals and solver (a minimal file's are NaN, which it does not write)
    return dataclasses.replace(cal, frame_names=names, tcp_offset=offset,
                               warnings=tuple(warnings),
                               residuals=Residuals(0.05, corner_sigma_px=0.02,
                                                   per_frame_rms_px={"f0001": 0.05}),
                               solver=SolverReport(Convergence(True, "ok", "robust", "TSAI",
                                                               2.0, 1.0, 9)))


CASES = {  # name -> (setup, link-to-optical, tcp offset)
    "eye-to-hand, optical": (Setup.EYE_TO_HAND, None, None),
    "eye-to-hand, rep103 link": (Setup.EYE_TO_HAND, "rep103", None),
    "eye-in-hand, TCP offset known, rep103 link": (Setup.EYE_IN_HAND, "rep103", TCP_OFFSET),
    "eye-in-hand, TCP offset known, given link": (Setup.EYE_IN_HAND,
                                                  "0.01 -0.015 0.002 -1.5708 0.001 -1.5707",
                                                  TCP_OFFSET),
    "eye-in-hand, TCP offset unknown": (Setup.EYE_IN_HAND, None, None),
}


def expected(case: str):
    """(parent, child, T) the case must publish, computed here from the definitions."""
    setup, link, offset = CASES[case]
    cal = calibration(setup)
    T = cal.hand_eye.T_mount_camera
    parent = NAMES.base if setup is Setup.EYE_TO_HAND else NAMES.tcp
    if offset is not None:
        T = _T(offset[3:], offset[:3]) @ T  # T_flange_tcp @ T_tcp_camera
        parent = NAMES.flange
    child = NAMES.camera_optical
    if link == "rep103":
        T, child = T @ np.linalg.inv(rep103()), NAMES.camera_link
    elif link is not None:
        v = [float(x) for x in link.split()]
        T_link_optical = np.eye(4)
        T_link_optical[:3, :3] = Rotation.from_euler("xyz", v[3:]).as_matrix()
        T_link_optical[:3, 3] = v[:3]
        T, child = T @ np.linalg.inv(T_link_optical), NAMES.camera_link
    return parent, child, T


def exported(case: str, fmt: str) -> tuple[str, ExportInput]:
    setup, link, offset = CASES[case]
    names = dataclasses.replace(NAMES, link_to_optical=parse_link_to_optical(link, "test"))
    cal = calibration(setup, names,
                      None if offset is None else offset)
    data = ExportInput.of(cal)
    return export(data, fmt), data


def assert_same(got, case):
    parent, child, T = expected(case)
    assert (got[0], got[1]) == (parent, child)
    np.testing.assert_allclose(got[2], T, atol=TOL, rtol=0)


@pytest.mark.parametrize("case", CASES)
def test_ros1_command_line(case):
    text, _ = exported(case, "ros1")
    lines = command_lines(text, "rosrun tf2_ros static_transform_publisher")
    assert len(lines) == 1  # one transform to run; the others are commented out
    assert_same(ros1_static_transform_publisher(lines[0]), case)


@pytest.mark.parametrize("case", CASES)
def test_ros2_command_line_flag_form(case):
    text, _ = exported(case, "ros2")
    lines = command_lines(text, "ros2 run tf2_ros static_transform_publisher")
    assert len(lines) == 1 and "--child-frame-id" in lines[0] and "--qw" in lines[0]
    assert_same(ros2_static_transform_publisher(lines[0]), case)


def run_launch_file(text: str, monkeypatch) -> list[dict]:
    """Execute a ROS 2 launch file with stand-ins for launch / launch_ros that record the
    Node(...) keyword arguments, as ``ros2 launch`` would build them."""
    nodes = []
    launch = types.ModuleType("launch")
    launch.LaunchDescription = lambda entities: list(entities)
    actions = types.ModuleType("launch_ros.actions")

    def node(**kwargs):
        nodes.append(kwargs)
        return kwargs
    actions.Node = node
    launch_ros = types.ModuleType("launch_ros")
    launch_ros.actions = actions
    for name, module in (("launch", launch), ("launch_ros", launch_ros),
                         ("launch_ros.actions", actions)):
        monkeypatch.setitem(sys.modules, name, module)
    scope: dict = {}
    exec(compile(text, "camera.launch.py", "exec"), scope)  # noqa: S102 - the file under test
    description = scope["generate_launch_description"]()
    assert description == nodes
    return nodes


@pytest.mark.parametrize("case", CASES)
def test_ros2_launch_file(case, monkeypatch):
    text, _ = exported(case, "launch")
    nodes = run_launch_file(text, monkeypatch)
    assert len(nodes) == 1
    node = nodes[0]
    assert node["package"] == "tf2_ros" and node["executable"] == "static_transform_publisher"
    assert_same(ros2_static_transform_publisher(node["arguments"]), case)


def urdf_joint(xml_text: str, tmp_path, name="robot.urdf.xacro"):
    """The file through ROS's xacro, then ROS's urdf_parser_py: the one joint's frames and
    T_parent_child (URDF origin: xyz, then rpy about the fixed axes)."""
    import xacro
    from urdf_parser_py.urdf import URDF

    path = tmp_path / name
    path.write_text(xml_text)
    doc = xacro.process_file(str(path))
    robot = URDF.from_xml_string(doc.toxml())
    (joint,) = robot.joints
    assert joint.type == "fixed"
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", joint.origin.rpy).as_matrix()
    T[:3, 3] = joint.origin.xyz
    return joint.parent, joint.child, T


@pytest.mark.parametrize("case", CASES)
def test_urdf_joint_through_xacro_and_urdf_parser(case, tmp_path):
    text, _ = exported(case, "urdf")
    assert_same(urdf_joint(text, tmp_path), case)


MOVEIT_XACRO = """<?xml version="1.0"?>
<robot name="cell" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="mount" value="${xacro.load_yaml('camera_mount.yaml')['camera_mount']}"/>
  <link name="${mount['parent_frame']}"/>
  <link name="${mount['child_frame']}"/>
  <joint name="camera_joint" type="fixed">
    <parent link="${mount['parent_frame']}"/>
    <child link="${mount['child_frame']}"/>
    <origin xyz="${mount['xyz'][0]} ${mount['xyz'][1]} ${mount['xyz'][2]}"
            rpy="${mount['rpy'][0]} ${mount['rpy'][1]} ${mount['rpy'][2]}"/>
  </joint>
</robot>
"""


@pytest.mark.parametrize("case", CASES)
def test_moveit_yaml_through_xacro_load_yaml(case, tmp_path):
    text, data = exported(case, "moveit")
    (tmp_path / "camera_mount.yaml").write_text(text)
    assert_same(urdf_joint(MOVEIT_XACRO, tmp_path), case)
    others = yaml.safe_load(text)["other_forms"]
    assert set(others) == {tf.key for tf in data.alternatives()}
    for tf in data.alternatives():  # the quaternion and the rpy of every form agree
        q = np.asarray(others[tf.key]["quaternion_xyzw"])
        R = Rotation.from_euler("xyz", others[tf.key]["rpy"]).as_matrix()
        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), R, atol=TOL)
        np.testing.assert_allclose(R, tf.T[:3, :3], atol=TOL)


@pytest.mark.parametrize("case", CASES)
def test_easy_handeye_file_loads(case):
    text, data = exported(case, "easy_handeye")
    frame, child, T, params = easy_handeye_load(yaml.safe_load(text))
    assert_same((frame, child, T), case)
    setup = CASES[case][0]
    assert params["eye_on_hand"] is (setup is Setup.EYE_IN_HAND)
    kind = "eye_on_hand" if setup is Setup.EYE_IN_HAND else "eye_on_base"
    # the file name the hint gives is the one easy_handeye's publisher looks for
    assert f"~/.ros/easy_handeye/{easy_handeye_filename(params['namespace'])}" in text
    assert easy_handeye_filename(params["namespace"]) == f"armcal_{kind}.yaml"
    assert params["tracking_marker_frame"] == NAMES.board


@pytest.mark.parametrize("case", CASES)
def test_easy_handeye2_file_loads(case):
    text, _ = exported(case, "easy_handeye2")
    frame, child, T, params = easy_handeye2_load(text)
    assert_same((frame, child, T), case)
    assert params["calibration_type"] == ("eye_in_hand" if CASES[case][0] is Setup.EYE_IN_HAND
                                          else "eye_on_base")
    assert f"calibrations/{params['name']}.calib" in text


def ur_poses(text: str) -> dict[str, np.ndarray]:
    """URScript ``name = p[x, y, z, rx, ry, rz]`` lines -> T (rotation vector, rad)."""
    out = {}
    for name, body in re.findall(r"^(\w+) = p\[([^\]]*)\]$", text, re.M):
        v = [float(x) for x in body.split(",")]
        assert np.linalg.norm(v[3:]) <= np.pi + 1e-9  # what PolyScope shows
        out[name] = _T(v[3:], v[:3])
    return out


@pytest.mark.parametrize("case", CASES)
def test_ur_poses(case):
    text, _ = exported(case, "ur")
    poses = ur_poses(text)
    setup, _, offset = CASES[case]
    cal = calibration(setup)
    X = cal.hand_eye.T_mount_camera
    if setup is Setup.EYE_TO_HAND:
        np.testing.assert_allclose(poses["base_camera"], X, atol=TOL)
        assert "Feature" in text
    else:
        np.testing.assert_allclose(poses["tcp_camera"], X, atol=TOL)
        if offset is not None:  # the camera as a TCP on the flange
            np.testing.assert_allclose(poses["flange_camera"],
                                       _T(offset[3:], offset[:3]) @ X, atol=TOL)
            assert "Installation > General > TCP" in text
        else:
            assert "flange_camera" not in poses
    assert not any("link" in name for name in poses)  # the controller sees the optical frame


def test_eye_in_hand_without_tcp_offset_says_so():
    text, data = exported("eye-in-hand, TCP offset unknown", "ros2")
    notes = data.notes()
    assert any("TCP offset is unknown" in n and "--tcp-offset" in n for n in notes)
    assert any("link-to-optical" in n for n in notes)  # and names the optical frame problem
    assert "NOTE: the TCP offset is unknown" in text


def test_calibration_warnings_are_carried_into_every_format():
    cal = calibration(Setup.EYE_TO_HAND, warnings=("square size pulled 2.5 %",))
    for fmt in FORMATS:
        assert "lists 1 warning(s)" in export(ExportInput.of(cal), fmt), fmt


def test_unknown_format_is_an_input_error():
    from armcal.core.errors import InputError

    with pytest.raises(InputError, match="--format must be one of ros1, ros2, launch"):
        export(ExportInput.of(calibration(Setup.EYE_TO_HAND)), "ros3")


def test_rpy_is_ros_fixed_axis_xyz_as_scipy_computes_it():
    rng = np.random.default_rng(3)
    for R in Rotation.random(200, random_state=rng):
        T = np.eye(4)
        T[:3, :3] = R.as_matrix()
        np.testing.assert_allclose(rpy_of(T), R.as_euler("xyz"), atol=1e-9)
        # and tf2's setRPY of those angles is the same rotation
        q = tf2_set_rpy(*rpy_of(T))
        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), T[:3, :3], atol=1e-9)
    for pitch in (np.pi / 2, -np.pi / 2):  # gimbal lock: still the same rotation
        M = Rotation.from_euler("xyz", [0.4, pitch, -1.1]).as_matrix()
        back = Rotation.from_euler("xyz", rpy_of(M)).as_matrix()
        np.testing.assert_allclose(back, M, atol=1e-9)
