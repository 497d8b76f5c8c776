"""The one exception family of armcal.

Every error armcal raises on purpose derives from :class:`ArmcalError`. Only the CLI turns them
into exit codes (``exit_code`` below); library code raises and never exits.

- :class:`InputError` (exit 2): a file, value or argument is not what was expected. The message
  names the file / line / value and what was expected.
- :class:`DegenerateDataError` (exit 2): the data are readable but cannot determine the answer
  (too few frames, rotation about one axis, a board that never appears).
- :class:`DeviceError` (exit 1): a robot or camera is not reachable, not ready, or failed.
- :class:`SafetyError` (exit 1): a motion was refused or stopped for safety (workspace, speed,
  protective or emergency stop).
- :class:`ValidationFailed` (exit 1): a calibration did not meet its validation thresholds.
- :class:`NeedsAttention` (exit 3): a calibration was written, but its verdict says it needs
  attention (a parameter the frames pulled beyond its prior was held; the file names the other
  answer).
"""

from __future__ import annotations

from typing import Any

#: Longest value representation put in a message (longer ones are cut).
MAX_VALUE_CHARS = 60

class ArmcalError(Exception):
    """Root of every error armcal raises on purpose. ``str(err)`` is a one-line message."""

    exit_code: int = 2


class InputError(ArmcalError):
    """Bad input: names the file, line or value and what was expected."""

    exit_code = 2


class DegenerateDataError(ArmcalError):
    """The data cannot determine the answer; the message says what cannot be determined."""

    exit_code = 2


class DeviceError(ArmcalError):
    """A robot or camera could not be reached, was not ready, or failed mid-operation."""

    exit_code = 1


class SafetyError(DeviceError):
    """A motion was refused or interrupted for safety reasons."""

    exit_code = 1


class ProtectiveStopError(SafetyError):
    """The arm is (or went) into a protective or emergency stop."""


class LinkLostError(DeviceError):
    """The connection to a device dropped (or a deadline expired waiting for it)."""


class ValidationFailed(ArmcalError):
    """A calibration did not meet its validation thresholds."""

    exit_code = 1


class NeedsAttention(ArmcalError):
    """A calibration was written but needs attention before it is used (its verdict says
    why)."""

    exit_code = 3


def short_repr(value: Any) -> str:
    """``repr(value)`` on one line, cut to about :data:`MAX_VALUE_CHARS` characters (for the
    ``got ...`` part of a message)."""
    text = repr(value)
    if "\n" in text:  # e.g. a numpy array: one line
        text = " ".join(text.split())
    if len(text) <= MAX_VALUE_CHARS:
        return text
    text = text[:MAX_VALUE_CHARS - 3] + "..."
    if isinstance(value, str):
        return f"{text} ({len(value)} characters)"
    if hasattr(value, "__len__"):
        return f"{text} ({len(value)} items)"
    return text
