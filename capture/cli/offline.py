"""Offline commands: ``armcal import``, ``detect``, ``intrinsics``."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table
from rich.text import Text

from armcal.capture.cli.terminal import TerminalUI, console, handle_errors, say
from armcal.core.errors import InputError


@handle_errors
def import_cmd(
    images_dir: Path = typer.Argument(..., help="Folder of images (other files are ignored)."),
    poses: Path = typer.Option(..., "--poses", help="CSV image,x,y,z,rx,ry,rz (or "
                               "image,x,y,z,qx,qy,qz,qw); text, one 4x4 or x y z qx qy qz qw per "
                               "line; or .mat"),
    board: Path = typer.Option(..., "--board", help="Board YAML (docs/design.md, 'Board file')."),
    out: Path = typer.Option(..., "--out", help="New session folder."),
    intrinsics: Path = typer.Option(None, "--intrinsics", help="Intrinsics YAML (ROS layout)."),
    setup: str = typer.Option("eye-to-hand", "--setup", help="eye-to-hand or eye-in-hand."),
    quaternion_order: str = typer.Option(
        None, "--quaternion-order", help="xyzw (default) or wxyz: the quaternion order of a "
        "text pose file without a header line."),
    workers: int = typer.Option(None, "--workers", min=1, help="Processes that decode and "
                                "detect (default: cores)."),
) -> None:
    """Make a session from a folder of images and a file of robot poses; the board is detected
    in each image as it is read (the detections are cached for solve)."""
    from armcal.capture.workflows.importing import frames_without_board, import_images

    ui = TerminalUI()
    summary = import_images(images_dir, poses, board, out, setup=setup,
                            intrinsics_file=intrinsics, ui=ui, quaternion_order=quaternion_order,
                            workers=workers)
    for message in summary.warnings:
        ui.warn(message)
    say(f"imported {summary.n_frames} frames ({summary.image_size[0]}x{summary.image_size[1]}, "
        f"{setup}) into {summary.session_path}")
    missed = frames_without_board(summary)
    if summary.inspections:
        say(f"board found in {len(summary.inspections) - len(missed)} of "
            f"{len(summary.inspections)} frames (detections cached for solve)")
    if missed:
        shown = ", ".join(missed[:10])
        ui.warn(f"no board detected in {len(missed)} frame(s): {shown}"
                f"{' ...' if len(missed) > 10 else ''}; `armcal detect {summary.session_path}` "
                "shows why")


@handle_errors
def detect_cmd(
    session_dir: Path = typer.Argument(..., help="Session folder."),
    overlays: Path = typer.Option(None, "--overlays", help="Write overlay images to this folder."),
    workers: int = typer.Option(None, "--workers", min=1, help="Processes (default: cores)."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Detect again even when cached."),
) -> None:
    """Detect the board in every frame and print a per-frame table."""
    from armcal.capture.workflows.detection import detect_with_progress, load_session_checked

    ui = TerminalUI()
    session = load_session_checked(session_dir, ui)
    if not session.frames:
        raise InputError(f"{session_dir}: the session has no frames")
    detections = detect_with_progress(session, ui, workers, use_cache=not no_cache)
    table = Table(title=Text(f"detections in {session_dir}"))
    for column in ("frame", "found", "corners", "method", "sharpness", "reason"):
        table.add_column(column, justify="right" if column in ("corners", "sharpness") else "left")
    for frame in session.frames:
        det = detections[frame.id]
        table.add_row(Text(frame.id), Text("yes") if det.found else Text("no", style="red"),
                      Text(str(len(det.ids))), Text(det.method or "-"),
                      Text(f"{det.sharpness:.0f}"), Text(det.reason or ""))
    console.print(table)
    n_found = sum(d.found for d in detections.values())
    say(f"board found in {n_found} of {len(detections)} frames")
    if overlays is not None:
        from armcal.capture.report.overlays import write_detection_overlays

        paths = write_detection_overlays(session, detections, overlays)
        say(f"wrote {len(paths)} overlay images to {overlays}")
    if n_found == 0:
        raise InputError(f"{session_dir}: the board was not found in any frame")


@handle_errors
def intrinsics_cmd(
    session_dir: Path = typer.Argument(..., help="Session folder."),
    out: Path = typer.Option(None, "-o", "--out", help="Output (default SESSION/intrinsics.yaml)."),
    force: bool = typer.Option(False, "--force", help="Replace the session's intrinsics."),
) -> None:
    """Estimate camera intrinsics from the session's own detections and write them (ROS)."""
    from armcal.capture.workflows.offline import session_intrinsics

    outcome = session_intrinsics(session_dir, out, force=force, ui=TerminalUI())
    intr = outcome.estimate.intrinsics
    K = intr.K
    say(f"intrinsics from {outcome.n_frames} frames: RMS {intr.rms_px:.3f} px")
    table = Table("parameter", "value", "std")
    std = intr.std or {}
    for name, value in (("fx", K[0, 0]), ("fy", K[1, 1]), ("cx", K[0, 2]), ("cy", K[1, 2])):
        table.add_row(Text(name), Text(f"{value:.2f}"), Text(f"{std.get(name, float('nan')):.2f}"))
    for name, value in zip(("k1", "k2", "p1", "p2", "k3"), intr.dist):
        table.add_row(Text(name), Text(f"{value:.5f}"),
                      Text(f"{std.get(name, float('nan')):.5f}"))
    console.print(table)
    say(f"wrote {outcome.written_to}")
