"""The ``armcal`` command line: the composition root.

Every command module defines plain functions (parse options, call a workflow, print); this module
registers them on one typer app. Only the CLI turns errors into exit codes
(:func:`armcal.capture.cli.terminal.handle_errors`) and only :mod:`armcal.capture.cli.devices`
chooses real or simulated drivers.
"""

from __future__ import annotations

import signal

import typer

from armcal.capture.cli import capture, check, demo, export, offline, report, solve, validate

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Camera-to-robot calibration for Universal Robots cells.")

COMMANDS = (
    ("import", offline.import_cmd), ("detect", offline.detect_cmd),
    ("intrinsics", offline.intrinsics_cmd), ("solve", solve.solve_cmd),
    ("validate", validate.validate_cmd), ("report", report.report_cmd),
    ("check", check.check_cmd), ("plan", capture.plan_cmd), ("capture", capture.capture_cmd),
    ("demo", demo.demo_cmd), ("export", export.export_cmd),
)


def version_text() -> str:
    """``armcal X.Y.Z`` (the installed distribution's version)."""
    from armcal.capture.workflows.about import armcal_version

    return f"armcal {armcal_version()}"


def _print_version(value: bool) -> None:
    if value:
        typer.echo(version_text())
        raise typer.Exit(0)


@app.callback()
def _options(version: bool = typer.Option(False, "--version", callback=_print_version,
                                          is_eager=True, help="Print the version and exit.")
             ) -> None:
    """Camera-to-robot calibration for Universal Robots cells."""


for _name, _command in COMMANDS:
    app.command(_name)(_command)


def quiet_opencv() -> None:
    """Silence OpenCV's own log lines (hand-eye, V4L2): armcal reports failures in its words."""
    import cv2

    logging = getattr(getattr(cv2, "utils", None), "logging", None)
    if logging is not None and hasattr(logging, "setLogLevel"):
        logging.setLogLevel(logging.LOG_LEVEL_SILENT)


def interrupt_on_termination() -> None:
    """SIGTERM (``kill``, a supervisor stopping armcal) and SIGHUP (the terminal window closed)
    take the Ctrl-C path: the arm is stopped, the session closed with an ``interrupted`` record
    and resumable, exit 130. A signal the caller ignores (``nohup``'s SIGHUP) stays ignored."""
    def raise_interrupt(signum, frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, raise_interrupt)


def main() -> None:
    """Console-script entry point."""
    interrupt_on_termination()
    quiet_opencv()
    app(prog_name="armcal")
