"""The cell config as a command reads it: a file the user names, or the built-in simulated cell.

Read once and validated (:class:`~armcal.capture.store.cell_config.CellConfig`); what the
commands need of it (drivers, plan settings, thresholds, frame names) is read off that object.
"""

from __future__ import annotations

from pathlib import Path

from armcal.capture.store.cell_config import CellConfig, builtin_config_path, load_cell_config

#: The built-in cell ``armcal check``, ``validate --live`` and ``demo`` use without --config.
BUILTIN_CELL = "sim_cell.yaml"


def load_cell(path: Path | None = None) -> CellConfig:
    """The cell config at ``path``, or the built-in simulated cell when None (InputError, exit
    2, on a missing or invalid file)."""
    return load_cell_config(path if path is not None else builtin_config_path(BUILTIN_CELL))
