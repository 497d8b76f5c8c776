"""``armcal import``'s use case: a session from images and poses, each image decoded once and the
board detected in it then (the detections cached for ``solve``); apart from the solver's, so
that importing loads none of it (no scipy)."""

from __future__ import annotations

from functools import partial
from pathlib import Path

from armcal.capture.store.importer import ImportSummary, import_session
from armcal.capture.store.records import frame_id_for
from armcal.capture.store.yaml_io import load_board, load_intrinsics
from armcal.capture.workflows.ui import UI, SilentUI
from armcal.core.frames import Setup
from armcal.core.workers import default_workers


def import_images(images_dir: Path, poses: Path, board_file: Path, out: Path, *,
                  setup: Setup = Setup.EYE_TO_HAND, intrinsics_file: Path | None = None,
                  ui: UI | None = None, quaternion_order: str | None = None,
                  workers: int | None = None) -> ImportSummary:
    """``armcal import``: a new session at ``out`` from images and a pose file
    (``quaternion_order``: ``"xyzw"`` or ``"wxyz"`` for a quaternion text file without a
    header line; None: x y z qx qy qz qw)."""
    from armcal.capture.workflows.detection import cache_detections, detect_pixels
    from armcal.solver import DetectorSettings

    ui = ui or SilentUI()
    board = load_board(board_file)
    intrinsics = load_intrinsics(intrinsics_file) if intrinsics_file is not None else None
    settings = DetectorSettings()
    with ui.progress("importing and detecting") as update:
        # the detections of the one decode, in the session's cache (written before the session
        # is renamed into place): solve and detect reuse them
        summary = import_session(
            images_dir, poses, board, out, setup=Setup.parse(setup, "--setup"),
            intrinsics=intrinsics, progress=update, quaternion_order=quaternion_order,
            inspect=partial(detect_pixels, board=board, settings=settings),
            workers=workers or default_workers(),
            before_commit=lambda session, found: cache_detections(session, found, settings,
                                                                  ui.warn))
    return summary


def frames_without_board(summary: ImportSummary) -> list[str]:
    """The ids of the imported frames in which the board was not detected (in frame order)."""
    return [frame_id_for(k + 1) for k, (_, det) in enumerate(summary.inspections)
            if not det.get("found")]
