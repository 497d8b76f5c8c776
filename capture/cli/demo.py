"""``armcal demo``: the whole guided session on the built-in simulated cell, no prompts.

Explore, plan, capture adaptively, solve (bootstrap error bars, cross-validation), capture fresh
held-out poses and validate on them, then print the result beside the simulated truth
(:func:`armcal.capture.workflows.demo.run_demo`; this module prints its events).
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import typer
from rich.table import Table

from armcal.capture.cli.terminal import TerminalUI, console, handle_errors, say


@handle_errors
def demo_cmd(
    out: Path = typer.Option(None, "--out", help="Folder for the demo's sessions "
                             "(default: a new armcal-demo-<time> folder here)."),
    n_bootstrap: int = typer.Option(100, "--bootstrap", min=0, help="Bootstrap resamples."),
) -> None:
    """A complete calibration on the built-in simulated cell, checked against its truth."""
    from armcal.capture.cli.devices import open_arm, open_camera, sim_truth
    from armcal.capture.cli.plans import make_confirm_plan
    from armcal.capture.workflows.config import load_cell
    from armcal.capture.workflows.demo import run_demo
    from armcal.capture.workflows.settings import guided_settings

    cfg = load_cell()
    out = out or Path(f"armcal-demo-{dt.datetime.now():%Y%m%d-%H%M%S}")
    ui = TerminalUI()
    confirm = make_confirm_plan(cfg.robot.limits, guided_settings(cfg).capture, True)
    events = run_demo(cfg, out, arm=open_arm(cfg), camera=open_camera(cfg),
                      truth=sim_truth(cfg).hand_eye, confirm_plan=confirm, ui=ui,
                      n_bootstrap=n_bootstrap)
    try:
        for event in events:
            ui.close()  # a capture's progress line ends with the step that drew it
            _show(event)
    finally:
        ui.close()


def _show(event) -> None:
    """One event of the demo on the terminal."""
    from armcal.capture.cli.summary import print_summary
    from armcal.capture.cli.validate import print_report
    from armcal.capture.workflows.demo import (
        DemoCaptured,
        DemoCompared,
        DemoSolved,
        DemoStage,
        DemoValidated,
    )

    if isinstance(event, DemoStage):
        console.rule(event.title)
    elif isinstance(event, DemoCaptured) and event.run is not None:
        run = event.run
        say(f"capture {run.outcome.ended}: {len(run.writer.frames)} frames stored of "
            f"{event.n_planned} planned poses, {len(run.outcome.skipped)} skipped. "
            f"{run.outcome.stop_message}")
    elif isinstance(event, DemoSolved):
        print_summary(event.saved.calibration)
    elif isinstance(event, DemoValidated):
        report = event.outcome.report
        print_report(report, f"calibration on {len(report.frames)} fresh poses")
    elif isinstance(event, DemoCompared):
        _show_comparison(event)


def _show_comparison(event) -> None:
    """The errors against the truth as a table, then the one-line verdict with the times."""
    import numpy as np

    truth = event.truth
    table = Table("quantity", "error vs truth")
    for name, (position_mm, rotation_deg) in truth.transforms.items():
        table.add_row(f"{name} position", f"{position_mm:.3f} mm")
        table.add_row(f"{name} rotation", f"{rotation_deg:.4f} deg")
    solved_mm, true_mm = truth.square_size_mm
    table.add_row("square size", f"{solved_mm:.4f} mm solved vs {true_mm:.4f} mm true "
                  f"({(solved_mm - true_mm) / true_mm * 100:+.3f} %)")
    console.print(table)
    camera = event.camera_transform
    position_mm, rotation_deg = truth.transforms[camera]
    solved = event.saved.solved.calibration
    unc = solved.uncertainty
    sigma = "" if unc is None else (
        f" (1-sigma {np.linalg.norm(unc.transforms[camera].translation_std_mm):.3f} mm and "
        f"{np.linalg.norm(unc.transforms[camera].rotation_std_deg):.4f} deg: the error is "
        f"{position_mm / np.linalg.norm(unc.transforms[camera].translation_std_mm):.2f} and "
        f"{rotation_deg / np.linalg.norm(unc.transforms[camera].rotation_std_deg):.2f} of them)")
    say(f"camera position error {position_mm:.3f} mm, rotation error {rotation_deg:.4f} deg"
        f"{sigma}; frames used {len(solved.frames.used)} of {event.n_captured} captured; wall "
        f"time {event.wall_s:.1f} s (capture {event.capture_s:.1f} s, solve "
        f"{event.solve_s:.1f} s)")
    say(f"sessions and calibration in {event.out}")
