"""``armcal validate``: does a calibration predict where the board appears on frames it never
saw? Exit 0 when every threshold holds, 1 when one does not, 2 on bad input. The verdict is the
first line printed."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table
from rich.text import Text

from armcal.capture.cli.terminal import TerminalUI, console, handle_errors, say
from armcal.core.errors import InputError, ValidationFailed


def print_report(report, header: str) -> None:
    """The verdict line, the per-frame table and the thresholds."""
    verdict = Text("PASS", style="bold green") if report.passed else Text("FAIL",
                                                                          style="bold red")
    reasons = "" if report.passed else ": " + "; ".join(report.failures)
    console.print(Text.assemble(verdict, f" {header}: RMS {report.rms_mm:.3f} mm at the board "
                                f"({report.rms_px:.3f} px), 95th percentile {report.p95_mm:.3f} "
                                f"mm, max {report.max_mm:.3f} mm{reasons}"), highlight=False)
    table = Table("frame", "corners", "rms px", "max px", "rms mm", "max mm", "depth m")
    for f in report.frames:
        table.add_row(*(Text(v) for v in (f.frame_id, str(f.n_corners), f"{f.rms_px:.3f}",
                                           f"{f.max_px:.3f}", f"{f.rms_mm:.3f}",
                                           f"{f.max_mm:.3f}", f"{f.depth_m:.3f}")))
    console.print(table)
    limits = ", ".join(f"{k} <= {v:g}" for k, v in report.thresholds.items())
    say(f"thresholds: {limits}")


def print_drift(d, against: Path, limit_mm: float | None = None) -> None:
    verdict = (f"; limit {limit_mm:g} mm: {'PASS' if d.max_mm <= limit_mm else 'FAIL'}"
               if limit_mm is not None else "; not judged (no validation.drift_mm)")
    say(f"drift against {against}: RMS {d.rms_mm:.3f} mm, max {d.max_mm:.3f} mm over "
        f"{d.n_points} workspace points (0.5-1.5 m in view), rotation "
        f"{d.rotation_deg:.4f} deg, camera origin moved {d.camera_shift_mm:.3f} mm{verdict}")


@handle_errors
def validate_cmd(
    calibration: Path = typer.Argument(..., help="Calibration YAML written by armcal solve."),
    session_dir: Path = typer.Argument(..., help="Session with frames the solve did not use "
                                       "(with --live: a new folder to capture into)."),
    rms_mm: float = typer.Option(None, "--rms-mm", help="Threshold: RMS error at the board, mm."),
    p95_mm: float = typer.Option(None, "--p95-mm", help="Threshold: 95th percentile, mm."),
    rms_px: float = typer.Option(None, "--rms-px", help="Threshold: RMS error, px."),
    live: bool = typer.Option(False, "--live", help="Capture fresh poses first (needs --config)."),
    config: Path = typer.Option(None, "--config", help="Cell config (for --live and thresholds)."),
    poses: int = typer.Option(6, "--poses", min=1, help="With --live: fresh poses to capture."),
    yes: bool = typer.Option(False, "--yes", help="With --live: move without asking."),
    against: Path = typer.Option(None, "--against", help="Report drift from an older calibration "
                                 "of the same cell (another cell or setup: exit 2)."),
    drift_mm: float = typer.Option(None, "--drift-mm", help="With --against: fail past this "
                                   "drift, mm (default: the config's validation.drift_mm)."),
) -> None:
    """Validate a calibration on frames it was not solved from; exit 1 when it fails."""
    from armcal.capture.workflows.config import load_cell
    from armcal.capture.workflows.validate import drift_between, thresholds_from, validate_session

    if calibration.is_dir() and not session_dir.is_dir() and not live:
        raise InputError(f"{calibration} is a folder and {session_dir} is not: the arguments "
                         "look swapped; the calibration file comes first: armcal validate "
                         "CALIBRATION.yaml SESSION_DIR")
    ui = TerminalUI()
    cfg = None
    if config is not None or live:
        cfg = load_cell(config)
    limits = thresholds_from(cfg.validation if cfg else None, rms_mm, p95_mm, rms_px)
    if live:
        from armcal.capture.cli.devices import open_arm, open_camera
        from armcal.capture.cli.plans import make_confirm_plan
        from armcal.capture.workflows.capture import capture_validation_poses
        from armcal.capture.workflows.settings import guided_settings

        confirm = make_confirm_plan(cfg.robot.limits, guided_settings(cfg).capture, yes)
        try:
            capture_validation_poses(cfg, calibration, session_dir, poses, arm=open_arm(cfg),
                                     camera=open_camera(cfg), ui=ui, confirm_plan=confirm)
        finally:
            ui.close()
    outcome = validate_session(calibration, session_dir, limits, ui)
    drifted = drift_between(outcome.calibration, against) if against is not None else None
    report = outcome.report
    print_report(report, f"{calibration} on {len(report.frames)} held-out frames of {session_dir}")
    drift_limit = drift_mm if drift_mm is not None else (cfg.validation.drift_mm if cfg else None)
    if drifted is not None:
        print_drift(drifted, against, drift_limit)
    if not report.passed:
        raise ValidationFailed(f"calibration {calibration} failed validation: "
                               + "; ".join(report.failures))
    if drifted is not None and drift_limit is not None and not drifted.max_mm <= drift_limit:
        raise ValidationFailed(f"calibration {calibration} is {drifted.max_mm:.3f} mm from "
                               f"{against} in view, over the drift limit {drift_limit:g} mm")
