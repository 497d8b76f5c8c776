"""``armcal plan`` and ``armcal capture``: the guided session at the robot.

Nothing moves before the user has seen the plan and said yes (or passed ``--yes``); Ctrl-C stops
the arm and leaves a closed, resumable session.
"""

from __future__ import annotations

from pathlib import Path

import typer

from armcal.capture.cli.terminal import TerminalUI, console, handle_errors, say


@handle_errors
def capture_cmd(
    config: Path = typer.Option(..., "--config", help="Cell config YAML."),
    out: Path = typer.Option(..., "--out", help="Session folder (new, or with --resume)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted session."),
    yes: bool = typer.Option(False, "--yes", help="Move without asking to confirm the plan."),
    solve: bool = typer.Option(True, "--solve/--no-solve", help="Solve when capture ends."),
) -> None:
    """Guided capture on a cell: plan, confirm, move, grab, store; then solve."""
    from armcal.capture.cli.devices import open_arm, open_camera
    from armcal.capture.cli.plans import make_confirm_plan, terminal_enter
    from armcal.capture.workflows.capture import run_capture
    from armcal.capture.workflows.config import load_cell
    from armcal.capture.workflows.settings import guided_settings

    cfg = load_cell(config)
    ui = TerminalUI()
    confirm = make_confirm_plan(cfg.robot.limits, guided_settings(cfg).capture, yes)
    try:
        run = run_capture(cfg, out, arm=open_arm(cfg), camera=open_camera(cfg), ui=ui,
                          confirm_plan=confirm, resume=resume, user_is_done=terminal_enter())
    finally:
        ui.close()
    say(f"capture {run.outcome.ended}: {len(run.writer.frames)} frames stored, "
        f"{len(run.outcome.skipped)} poses skipped. {run.outcome.stop_message}")
    if solve:
        from armcal.capture.cli.summary import print_summary
        from armcal.capture.workflows.calibrate import solve_and_save

        saved = solve_and_save(out, cfg, ui=ui)
        print_summary(saved.calibration)
        say(f"wrote {saved.path}")


@handle_errors
def plan_cmd(
    config: Path = typer.Option(..., "--config", help="Cell config YAML."),
    out: Path = typer.Option(None, "--out", help="Save the plan as YAML."),
    calibration: Path = typer.Option(None, "--calibration",
                                     help="Plan the full pose set with this (rough) calibration; "
                                     "without it, the exploration poses around the start pose."),
    n_poses: int = typer.Option(None, "--poses", min=3, help="Number of poses (full plan)."),
) -> None:
    """Print (and save) a plan. A dry run: nothing connects and nothing moves."""
    from armcal.capture.cli.plans import plan_table
    from armcal.capture.workflows.capture import dry_run_plan
    from armcal.capture.workflows.config import load_cell
    from armcal.capture.workflows.plan_file import save_plan_file

    cfg = load_cell(config)
    plan, title = dry_run_plan(cfg, calibration, n_poses)
    console.print(plan_table(plan, f"{title}: {len(plan.poses)} poses"))
    if out is not None:
        save_plan_file(out, plan)
        say(f"wrote {out}")
    say("dry run: nothing moved")
