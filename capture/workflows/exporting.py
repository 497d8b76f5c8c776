"""``armcal export``'s inputs and output: the calibration file read, its frame names resolved
(the file's, the cell config's, the command line's) and the TCP offset parsed; the rendered text
written atomically. The formats themselves are :mod:`armcal.capture.export`'s."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from armcal.capture.store.atomic import write_text_atomic
from armcal.capture.store.calibration_file import CalibrationFile, load_calibration
from armcal.capture.store.calibration_frames import (
    FrameNames,
    TcpOffsetRecord,
    parse_tcp_offset,
)
from armcal.capture.workflows.frame_names import frame_names_from


@dataclass(frozen=True)
class ExportSource:
    """What an export is made from: the calibration, the frame names it is published under,
    and the TCP offset given on the command line (None: the file's, if it records one)."""

    calibration: CalibrationFile
    frame_names: FrameNames
    tcp_offset: TcpOffsetRecord | None


def export_source(calibration: Path, config: Path | None = None, tcp_offset: str | None = None,
                  **frame_options) -> ExportSource:
    """Read ``calibration``, then resolve its frame names (:func:`frame_names_from` with the
    cell config ``config`` and ``frame_options``), then parse ``tcp_offset`` (``x,y,z,rx,ry,rz``,
    m and rad); InputError (exit 2) naming the first bad one."""
    cal = load_calibration(calibration)
    names = frame_names_from(cal.frame_names, config, **frame_options)
    return ExportSource(cal, names, parse_tcp_offset(tcp_offset) if tcp_offset else None)


def write_export(path: Path, text: str) -> None:
    """Write an export to ``path`` atomically (never seen half written)."""
    write_text_atomic(Path(path), text)
