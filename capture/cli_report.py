"""``armcal report``: write a self-contained HTML report of a solved session."""

from __future__ import annotations

from pathlib import Path

import typer

from capture.cli import app, console, handle_errors, warn


@app.command("report")
@handle_errors
def report_cmd(
    session_dir: Path = typer.Argument(..., help="Session folder (solved with armcal solve)."),
    calibration: Path = typer.Option(None, "--calibration",
                                     help="Calibration YAML (default SESSION/calibration.yaml)."),
    validation: Path = typer.Option(None, "--validation",
                                    help="Session of fresh poses to validate on (default: a "
                                    "'validation' folder inside or beside SESSION, if any)."),
    out: Path = typer.Option(None, "--out", help="Report folder (default SESSION/report)."),
) -> None:
    """Write an HTML report: result and error bars, residuals, coverage, poses, validation."""
    from capture.report import write_report
    from capture.session import load_session

    for message in load_session(session_dir).warnings:
        warn(message)
    with console.status("writing the report"):
        index = write_report(session_dir, calibration, validation, out)
    console.print(f"wrote {index}")
