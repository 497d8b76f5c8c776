"""A bad cell config stops every command at load: exit 2, ONE line naming the file and the key,
never a traceback (the three measured defects: a traceback for ``plan.n_poses: many``, a
silently ignored ``validation.rms_mmm``, a ``camera.v4l2`` typo only ``armcal check`` caught)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from armcal.capture.cli.app import app
from armcal.capture.store.cell_config import builtin_config_path

runner = CliRunner()


def _write(tmp_path: Path, name: str, **changes) -> Path:
    """A copy of the built-in config ``name`` with ``changes`` ({"plan.n_poses": ...}) and the
    board path made absolute (the copy lives elsewhere)."""
    source = builtin_config_path(name)
    data = yaml.safe_load(source.read_text())
    if isinstance(data["board"], str):
        data["board"] = str(source.parent / data["board"])
    for dotted, value in changes.items():
        *parents, last = dotted.split(".")
        node = data
        for key in parents:
            node = node.setdefault(key, {})
        node[last] = value
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _one_error_line(result, path: Path) -> str:
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert lines[0].startswith(f"error: {path}: "), lines[0]
    return lines[0]


def test_plan_n_poses_many_exits_2_naming_the_key(tmp_path):
    path = _write(tmp_path, "sim_cell.yaml", **{"plan.n_poses": "many"})
    line = _one_error_line(runner.invoke(app, ["plan", "--config", str(path)]), path)
    assert line.endswith("'plan.n_poses' must be an integer >= 3, got 'many'")


@pytest.mark.parametrize("command", [["plan"], ["check"], ["validate", "cal.yaml", "session"]],
                         ids=["plan", "check", "validate"])
def test_misspelt_validation_threshold_exits_2_with_a_suggestion(tmp_path, command):
    path = _write(tmp_path, "sim_cell.yaml", **{"validation.rms_mmm": 1})
    result = runner.invoke(app, [*command, "--config", str(path)])
    line = _one_error_line(result, path)
    assert line.endswith("unknown key 'validation.rms_mmm' (did you mean 'rms_mm'? known: "
                         "drift_mm, p95_mm, rms_mm, rms_px)")


def test_camera_typo_is_caught_by_plan_before_any_check(tmp_path):
    path = _write(tmp_path, "ur_cell_example.yaml", **{"camera.v4l2.fourc": "MJPG"})
    line = _one_error_line(runner.invoke(app, ["plan", "--config", str(path)]), path)
    assert "unknown key 'camera.v4l2.fourc' (did you mean 'fourcc'? known: " in line
    # and the same file without the typo plans (nothing connects in a dry run)
    good = _write(tmp_path, "ur_cell_example.yaml")
    result = runner.invoke(app, ["plan", "--config", str(good)])
    assert result.exit_code == 0, result.output
    assert "dry run: nothing moved" in result.output


@pytest.mark.parametrize("changes, words", [
    ({"robot.settle.dwell_s": "0.3"},
     "'robot.settle.dwell_s' must be a positive number, got '0.3'"),
    ({"robot.sim.tcp_offset": [0, 0, "up", 0, 0, 0]},
     "'robot.sim.tcp_offset' must be a list of 6 numbers (UR pose of the TCP on the flange, m "
     "and rad), got [0, 0, 'up', 0, 0, 0]"),
    ({"plan.depth_range": "wide"},
     "'plan.depth_range' must be [low <= 1, high >= 1] (times the start distance), got 'wide'"),
    ({"validation.p95_mm": -2}, "'validation.p95_mm' must be a positive number, or null, got -2"),
])
def test_wrong_types_name_key_expectation_and_value(tmp_path, changes, words):
    path = _write(tmp_path, "sim_cell.yaml", **changes)
    line = _one_error_line(runner.invoke(app, ["plan", "--config", str(path)]), path)
    assert line.endswith(words)


def test_a_huge_value_is_cut_short(tmp_path):
    path = _write(tmp_path, "sim_cell.yaml",
                  **{"robot.limits.workspace_max": [0.5] * 9999 + [7.25]})
    line = _one_error_line(runner.invoke(app, ["check", "--config", str(path)]), path)
    assert "'robot.limits.workspace_max' must be a list of 3 numbers" in line
    assert line.endswith("... (10000 items)") and "7.25" not in line
    assert len(line) < len(str(path)) + 200


def test_recovery_budgets_reach_the_capture_and_bad_ones_are_named(tmp_path):
    from armcal.capture.store.cell_config import load_cell_config
    from armcal.capture.workflows.settings import guided_settings

    path = _write(tmp_path, "sim_cell.yaml", **{"robot.recovery.camera_retry_budget_s": 5,
                                                "robot.recovery.pose_attempts": 3})
    capture = guided_settings(load_cell_config(path)).capture.recovery
    assert (capture.camera_retry_budget_s, capture.pose_attempts) == (5.0, 3)
    assert capture.arm_retry_budget_s == 30.0                      # the default kept
    path = _write(tmp_path, "sim_cell.yaml", **{"robot.recovery.pose_attempts": 0})
    line = _one_error_line(runner.invoke(app, ["plan", "--config", str(path)]), path)
    assert "'robot.recovery.pose_attempts'" in line and "1" in line
