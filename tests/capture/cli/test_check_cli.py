"""``armcal check`` on simulated cells: ready, not ready (with the reason), bad config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from armcal.capture.cli.app import app
from armcal.capture.store.cell_config import builtin_config_path

runner = CliRunner()


def _config(tmp_path: Path, **changes) -> Path:
    """A copy of the built-in sim cell with ``changes`` ({"robot.sim.fault": ...})."""
    data = yaml.safe_load(builtin_config_path().read_text())
    for dotted, value in changes.items():
        *parents, last = dotted.split(".")
        node = data
        for key in parents:
            node = node[key]
        node[last] = value
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _check(*args: str):
    return runner.invoke(app, ["check", *args])


def test_builtin_sim_cell_is_ready():
    result = _check()
    assert result.exit_code == 0, result.output
    out = result.output
    assert "robot mode 7 (running), safety mode 1 (normal)" in out
    assert "TCP pose: x 450.0 y 100.0 z 400.0 mm" in out
    assert "UR p[0.45000, 0.10" in out
    assert "TCP offset: x 0.0 y 0.0 z 50.0 mm" in out
    assert "camera (sim): driver sim, width 1280, height 720" in out
    assert "board found, 54 of 54 corners" in out
    assert out.strip().endswith("ready for capture")


@pytest.mark.parametrize("changes, reason", [
    ({"robot.sim.fault": "protective_stop"}, "not ready: protective stop is active"),
    ({"robot.sim.fault": "unreachable"}, "not ready: arm: sim arm: controller not reachable"),
    ({"robot.sim.speed_slider": 0.0}, "not ready: speed slider is at 0 %"),
    ({"camera.sim.fault": "unplugged"}, "not ready: camera: sim camera: device not found"),
    ({"camera.sim.fault": "dropped"}, "camera: sim camera: no frame after"),
    # the board turned away from the camera: it shows its back, so the frame shows no board
    # (a flat frame, which the detector rejects at once; on a noisy one its cascade takes ~10 s)
    ({"robot.sim.initial_pose": [0.45, 0.10, 0.40, 3.14159, 0.0, 0.0],
      "camera.sim.noise_std": 0.0, "camera.sim.light_gradient": 0.0}, "the board is not in view"),
], ids=["protective-stop", "arm-unreachable", "slider", "camera-unplugged", "camera-dropped",
        "board-away"])
def test_not_ready_exits_1_with_the_reason(tmp_path, changes, reason):
    result = _check("--config", str(_config(tmp_path, **changes)), "--timeout", "0.3")
    assert result.exit_code == 1, result.output
    assert reason in result.output
    assert "ready for capture" not in result.output.replace("not ready", "")
    assert "Traceback" not in result.output


def test_protective_stop_lists_every_reason_on_one_line(tmp_path):
    result = _check("--config", str(_config(tmp_path, **{"robot.sim.fault": "protective_stop"})))
    assert result.exit_code == 1
    lines = [line for line in result.output.splitlines() if "not ready" in line]
    assert lines == ["not ready: protective stop is active; control program is not running"]


@pytest.mark.parametrize("changes, fragment", [
    ({"robot.limits.max_speed": "fast"}, "'robot.limits.max_speed' must be a positive number"),
    ({"robot.sim.time_scale": -1}, "'robot.sim.time_scale' must be a positive number"),
    ({"camera.sim.width": 640}, "'camera.sim.width' is 640"),
])
def test_bad_config_exits_2_with_one_line(tmp_path, changes, fragment):
    path = _config(tmp_path, **changes)
    result = _check("--config", str(path))
    assert result.exit_code == 2, result.output
    text = result.output.strip()
    assert len(text.splitlines()) == 1, text
    assert fragment in text and str(path) in text


def test_missing_config_exits_2(tmp_path):
    result = _check("--config", str(tmp_path / "nope.yaml"))
    assert result.exit_code == 2
    assert "nope.yaml: cell config not found" in result.output


class _Spy:
    """A device whose every call fails, recording close()."""

    def __init__(self, error: Exception):
        self.error = error
        self.closed = 0

    def connect(self):
        raise self.error

    def open(self):
        raise self.error

    def close(self):
        self.closed += 1


def test_devices_are_closed_even_when_the_check_fails(monkeypatch):
    from armcal.capture.cli import devices
    from armcal.core.errors import DeviceError, InputError

    arm, camera = _Spy(DeviceError("arm gone")), _Spy(InputError("camera.yaml: broken"))
    monkeypatch.setattr(devices, "open_arm", lambda cfg: arm)
    monkeypatch.setattr(devices, "open_camera", lambda cfg: camera)
    result = _check()
    assert result.exit_code == 2  # the camera's InputError propagates ...
    assert "camera.yaml: broken" in result.output
    assert arm.closed == 1 and camera.closed == 1  # ... after both devices were closed


def test_sim_arm_and_camera_share_one_cell():
    import time

    from armcal.capture.cli.devices import open_arm, open_camera
    from armcal.capture.store.cell_config import load_cell_config

    cfg = load_cell_config(builtin_config_path())
    arm, camera = open_arm(cfg), open_camera(cfg)
    assert open_arm(cfg) is arm and open_camera(cfg) is camera  # built once per config
    other = load_cell_config(builtin_config_path())
    assert open_arm(other) is not arm
    arm.connect()
    target = arm.read_pose().T_base_tcp.copy()
    target[2, 3] += 0.02
    arm.move_to(target, speed=0.1, acceleration=0.5, deadline_s=5.0, kind="linear")
    camera.open()
    frame = camera.grab_after(time.monotonic(), timeout_s=5.0)
    # the camera rendered the board where this arm's tool truly was at the frame's time
    from armcal.solver.camera_model import project_board

    truth = cfg.truth
    T_base_tcp = arm.true_pose_at(frame.timestamp)
    # physically the tool is where it was sent, up to the arm's absolute error (1.5 mm RMS)
    assert np.linalg.norm(T_base_tcp[:3, 3] - target[:3, 3]) < 0.006
    px = project_board(truth.T_camera_board(T_base_tcp), camera.board.corner_points(),
                       truth.intrinsics)
    assert abs(px - camera.last_view.corners_px).max() < 1e-9
    camera.close()
    arm.close()


def test_real_drivers_are_constructed_without_contacting_anything():
    from armcal.capture.cli.devices import open_arm, open_camera
    from armcal.capture.store.cell_config import load_cell_config
    from armcal.drivers.ur.arm import URArm
    from armcal.drivers.v4l2.camera import V4L2Camera

    cfg = load_cell_config(builtin_config_path("ur_cell_example.yaml"))
    arm = open_arm(cfg)
    camera = open_camera(cfg)
    assert isinstance(arm, URArm) and arm.settings.host == "192.168.1.10"
    assert arm.limits.max_speed == 0.25 and arm.settings.settle_dwell_s == 0.3
    assert isinstance(camera, V4L2Camera) and camera.settings.device == "/dev/video0"


def test_arm_link_lost_after_the_arm_part_is_not_ready(monkeypatch):
    """The link drops after the arm was checked (while the camera is): not "ready"."""
    from armcal.capture.cli import devices
    from armcal.capture.store.cell_config import load_cell_config

    cfg = load_cell_config(builtin_config_path())
    arm, camera = devices.sim_cell(cfg)
    opened = camera.open

    def open_then_drop():
        report = opened()
        arm.drop_link()  # the arm part is done; its link goes now
        return report

    monkeypatch.setattr(camera, "open", open_then_drop)
    from armcal.capture.workflows import config

    monkeypatch.setattr(config, "load_cell", lambda path=None: cfg)  # this cell, once
    result = _check()
    assert result.exit_code == 1, result.output
    assert "not ready: arm: the link was lost after the arm was checked" in result.output
    assert "board found" in result.output  # the camera part itself passed
