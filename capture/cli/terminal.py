"""The terminal side of the CLI: consoles, the one-line error handler, and :class:`TerminalUI`
(the workflows' :class:`~armcal.capture.workflows.ui.UI` on a terminal).

Only the CLI turns :class:`~armcal.core.errors.ArmcalError` into exit codes (``handle_errors``):
0 success, 1 a device/safety/validation failure or an OS-level one (no space, read-only,
permission: the line names the path), 2 bad input or degenerate data, 130 Ctrl-C. No traceback
reaches the user. Messages are printed as plain text: rich markup is never interpreted in them
(table cells built from data are :class:`rich.text.Text` for the same reason).
"""

from __future__ import annotations

import contextlib
import errno
import functools
import os
import sys
import warnings
from collections.abc import Iterator
from concurrent.futures.process import BrokenProcessPool

import typer
from rich.console import Console
from rich.text import Text

from armcal.core.errors import ArmcalError, NeedsAttention

console = Console(soft_wrap=True)
err_console = Console(stderr=True)


def say(message: str) -> None:
    """One line on stdout, as plain text."""
    console.print(Text(str(message)), highlight=False, soft_wrap=True)


def warn(message: str) -> None:
    """One warning line on stderr (the message is plain text, never markup)."""
    err_console.print(Text.assemble(("warning:", "yellow"), " ", str(message)),
                      highlight=False, soft_wrap=True)


def fail_line(label: str, message: str) -> None:
    """One red-labelled line on stderr (``error: ...``, ``not ready: ...``)."""
    err_console.print(Text.assemble((f"{label}:", "bold red"), " ", str(message)),
                      highlight=False, soft_wrap=True)


#: Longest message printed; the rest is cut (an input's value never floods the terminal).
MAX_MESSAGE = 1000
_OS_HINTS = {
    errno.ENOSPC: "no space left on the device: free some space or write elsewhere",
    errno.EDQUOT: "disk quota exceeded: free some space or write elsewhere",
    errno.EROFS: "the file system is read-only: write elsewhere (-o/--out)",
    errno.EACCES: "permission denied: check the folder's permissions or write elsewhere",
    errno.EPERM: "operation not permitted: check the folder's permissions",
    errno.ENOENT: "no such file or folder (was it moved or deleted meanwhile?)",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.EISDIR: "is a folder, expected a file",
    errno.EMFILE: "too many open files",
    errno.EIO: "input/output error: the disk or its connection failed",
}


def os_error_line(exc: OSError) -> str:
    """One line for an OS-level failure, naming the path first."""
    hint = _OS_HINTS.get(exc.errno or -1) or exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is not None:
        where = str(exc.filename) + (f" -> {exc.filename2}" if exc.filename2 else "")
        return f"{where}: {hint}"
    return f"operating system error: {hint}"


def _one_line(message: str) -> str:
    text = " ".join(str(message).split())
    if len(text) > MAX_MESSAGE:
        text = f"{text[:MAX_MESSAGE]}... ({len(text) - MAX_MESSAGE} more characters)"
    return text


def handle_errors(func):
    """Run a command, turning every failure into one line on stderr and an exit code: armcal
    errors by their class (2 input, 1 device/validation), OS failures (no space, read-only,
    permission, a file gone meanwhile) 1 naming the path, Ctrl-C 130, anything else 1 as an
    internal error (ARMCAL_DEBUG=1 shows its traceback). Library warnings (numpy, scipy) are
    not printed."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return func(*args, **kwargs)
        except NeedsAttention as exc:
            fail_line("needs attention", _one_line(str(exc)))
            raise typer.Exit(exc.exit_code) from None
        except ArmcalError as exc:
            fail_line("error", _one_line(str(exc)))
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt:
            err_console.print("interrupted", highlight=False)
            raise typer.Exit(130) from None
        except OSError as exc:
            fail_line("error", _one_line(os_error_line(exc)))
            raise typer.Exit(1) from None
        except MemoryError:
            fail_line("error", "out of memory")
            raise typer.Exit(1) from None
        except BrokenProcessPool:
            fail_line("error", "a worker process died (killed, or out of memory?)")
            raise typer.Exit(1) from None
        except (typer.Exit, typer.Abort, typer.TyperException):
            raise
        except Exception as exc:  # noqa: BLE001 - the last line of defence: no traceback
            if os.environ.get("ARMCAL_DEBUG"):
                raise
            fail_line("error", _one_line(f"internal error (a bug in armcal, please report it): "
                                         f"{type(exc).__name__}: {exc}; ARMCAL_DEBUG=1 shows "
                                         "the traceback"))
            raise typer.Exit(1) from None

    return wrapper


class TerminalUI:
    """The workflows' UI on a terminal: info on stdout, warnings on stderr, a transient progress
    bar on terminals only (piped output stays line-clean), questions only at a terminal (a
    question without one is answered no, with a warning)."""

    def __init__(self):
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        self._capture = Progress(TextColumn("capturing"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.description}"), console=console,
                                 transient=True, disable=not console.is_terminal)
        self._task = None

    def info(self, message: str) -> None:
        say(message)

    def warn(self, message: str) -> None:
        warn(message)

    def confirm(self, question: str) -> bool:
        if not sys.stdin.isatty():
            warn(f"{question} -- no terminal to answer on: not recovering")
            return False
        with self.paused():
            return typer.confirm(question, default=False)

    def pose_status(self, done: int, total: int, message: str) -> None:
        say(f"[{done:>3}/{total}] {message}")
        if self._task is None:
            self._capture.start()
            self._task = self._capture.add_task("", total=total)
        self._capture.update(self._task, completed=done, total=total,
                             description=message.split(":")[0])

    @contextlib.contextmanager
    def progress(self, label: str, total: int | None = None) -> Iterator:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        with self.paused(), Progress(TextColumn("{task.description}"), BarColumn(),
                                     MofNCompleteColumn(), TimeElapsedColumn(), console=console,
                                     transient=True, disable=not console.is_terminal) as bar:
            task = bar.add_task(label, total=total)

            def update(done: int, total_now: int | None = None) -> None:
                bar.update(task, completed=done, total=total_now if total_now is not None
                           else total)

            yield update

    @contextlib.contextmanager
    def paused(self) -> Iterator[None]:
        live = self._task is not None and self._capture.live.is_started
        if live:
            self._capture.stop()
        try:
            yield
        finally:
            if live:
                self._capture.start()

    def close(self) -> None:
        if self._task is not None:
            self._capture.stop()
            self._task = None
