"""``armcal report``: write a self-contained HTML report of a solved session."""

from __future__ import annotations

from pathlib import Path

import typer

from armcal.capture.cli.terminal import TerminalUI, handle_errors, say


@handle_errors
def report_cmd(
    session_dir: Path = typer.Argument(..., help="Session folder (solved with armcal solve)."),
    calibration: Path = typer.Option(None, "--calibration",
                                     help="Calibration YAML (default SESSION/calibration.yaml)."),
    validation: Path = typer.Option(None, "--validation",
                                    help="Session of fresh poses to validate on (default: a "
                                    "'validation' folder inside or beside SESSION, if any)."),
    out: Path = typer.Option(None, "--out", help="Report folder (default SESSION/report)."),
    config: Path = typer.Option(None, "--config",
                                help="Cell config whose validation thresholds apply."),
) -> None:
    """Write an HTML report: result and error bars, residuals, coverage, poses, validation."""
    from armcal.capture.report.folder import write_report
    from armcal.capture.workflows.config import load_cell
    from armcal.capture.workflows.report_data import gather
    from armcal.capture.workflows.validate import thresholds_from

    ui = TerminalUI()
    thresholds = None
    if config is not None:
        thresholds = thresholds_from(load_cell(config).validation)
    with ui.progress("writing the report"):
        data = gather(session_dir, calibration, validation, thresholds)
        index = write_report(data, out if out is not None else Path(session_dir) / "report")
    for note in data.notes:  # what the report's notes say, on the terminal too
        ui.warn(note)
    say(f"wrote {index}")
