"""``armcal check``: is the cell ready for capture?

Exit codes: 0 ready; 1 not ready (the reasons on one line: "not ready: protective stop is
active; ..."), e.g. a stop, a device that cannot be reached, no frame, the board not in view, a
frame size other than the intrinsics', a link lost before the check ended; 2 a bad config.
Nothing moves and no motion command is sent: the check only reads. On a UR cell the controller's
state is read from its dashboard first, so the first blocking state (emergency stop, protective
stop, power off, brakes, no remote control; a program that cannot start once connecting) is the
reason; every step is bounded, and Ctrl-C always ends it (exit 130).

Simulated faults to try it with: ``robot.sim.fault`` (protective_stop, program_stopped,
emergency_stop, unreachable) and ``camera.sim.fault`` (unplugged, dropped) in a copy of
``configs/sim_cell.yaml``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from armcal.capture.cli.terminal import TerminalUI, fail_line, handle_errors, say


@handle_errors
def check_cmd(
    config: Annotated[Path | None, typer.Option(
        "--config", help="Cell config YAML (default: the built-in simulated cell).")] = None,
    timeout: Annotated[float, typer.Option(
        "--timeout", min=0.1, help="Seconds to wait for a frame.")] = 5.0,
) -> None:
    """Connect to the cell's arm and camera and say whether it is ready for capture."""
    from armcal.capture.cli.devices import open_arm, open_camera
    from armcal.capture.workflows.check import check_cell
    from armcal.capture.workflows.config import load_cell

    cfg = load_cell(config)
    arm = open_arm(cfg)  # constructing validates the driver settings; nothing is opened yet
    camera = open_camera(cfg)
    reasons = check_cell(cfg, arm, camera, TerminalUI(), timeout)
    if reasons:
        fail_line("not ready", "; ".join(reasons))
        raise typer.Exit(1)
    say("ready for capture")
