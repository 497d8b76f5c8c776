"""The frame names a calibration is written or exported under: the file's (or the defaults),
then the cell config's ``frame_names``, then the command line's (``armcal solve``, ``export``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from armcal.capture.store.calibration_frames import FrameNames, parse_link_to_optical


def frame_names_from(start: FrameNames, config: Path | None, **options) -> FrameNames:
    """``start`` with the cell config's ``frame_names`` and then the options'
    (``link_to_optical`` as text, the others frame ids; None keeps the one before)."""
    names = start
    if config is not None:  # the cell config's models (pydantic) load only when one is given
        from armcal.capture.workflows.config import load_cell

        names = load_cell(config).frame_names.frame_names(names)
    link = options.pop("link_to_optical", None)
    names = names.with_(**options)
    if link is not None:
        # 'none' drops the file's (or the config's) convention
        names = replace(names, link_to_optical=parse_link_to_optical(link, "--link-to-optical"))
    return names
