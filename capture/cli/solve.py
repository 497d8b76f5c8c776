"""``armcal solve``: calibrate a stored session and write the calibration YAML."""

from __future__ import annotations

from pathlib import Path

import typer

from armcal.capture.cli.options import (
    BASE_FRAME,
    BOARD_FRAME,
    CAMERA_FRAME,
    CAMERA_LINK_FRAME,
    FLANGE_FRAME,
    FRAMES_CONFIG,
    LINK_TO_OPTICAL,
    TCP_FRAME,
)
from armcal.capture.cli.terminal import TerminalUI, handle_errors, say


@handle_errors
def solve_cmd(
    session_dir: Path = typer.Argument(..., help="Session folder."),
    out: Path = typer.Option(None, "-o", "--out", help="Default SESSION/calibration.yaml."),
    cost: str = typer.Option("robust", "--cost", help="robust (default), trimmed or plain."),
    fix_square_size: bool = typer.Option(False, "--fix-square-size",
                                         help="Keep the board file's square size."),
    refine_intrinsics: bool = typer.Option(
        True, "--refine-intrinsics/--fix-intrinsics",
        help="Refine the intrinsics jointly (default; given ones under a factory-tolerance "
             "prior, estimated ones freely; the change is reported), or hold them."),
    n_bootstrap: int = typer.Option(100, "--bootstrap", min=0, help="Bootstrap resamples."),
    seed: int = typer.Option(0, "--seed", help="Seed of the bootstrap."),
    workers: int = typer.Option(None, "--workers", min=1,
                                help="Bootstrap worker processes (default: the cores, at most "
                                     "8; the result does not depend on it)."),
    robot_model: str = typer.Option("ur", "--robot-model",
                                    help="Arm preset: ur, industrial, cobot, calibrated."),
    robot_sigma_mm: float = typer.Option(None, "--robot-sigma-mm",
                                         help="Starting robot pose error per axis, mm "
                                              "(default: the preset's)."),
    robot_sigma_deg: float = typer.Option(None, "--robot-sigma-deg",
                                          help="Starting robot rotation error per axis, deg."),
    estimate_robot_sigma: bool = typer.Option(
        True, "--estimate-robot-sigma/--fixed-robot-sigma",
        help="Estimate the arm's pose error level from the data (default), or take the "
             "starting values as known."),
    square_tolerance: float = typer.Option(
        None, "--square-tolerance", help="Relative tolerance of the board's square size "
        "(default: the board file's square_size_tolerance, else 0.01)."),
    folds: int = typer.Option(5, "--folds", min=0, help="k-fold cross-validation (0: off)."),
    bootstrap_method: str = typer.Option(
        "auto", "--bootstrap-method", help="auto (default): one Gauss-Newton step per resample "
        "(a full re-solve for the trimmed cost); one-step; re-solve (each resample solved "
        "again: slower, the same error bars to 0.5 %)."),
    pose_model: str = typer.Option(
        "auto", "--pose-model", help="auto (default): per-frame pose corrections or the poses "
        "as reported, whichever predicts frames left out better; corrections: keep the "
        "corrections without comparing."),
    config: Path = FRAMES_CONFIG,
    base_frame: str = BASE_FRAME,
    flange_frame: str = FLANGE_FRAME,
    tcp_frame: str = TCP_FRAME,
    camera_link_frame: str = CAMERA_LINK_FRAME,
    camera_frame: str = CAMERA_FRAME,
    board_frame: str = BOARD_FRAME,
    link_to_optical: str = LINK_TO_OPTICAL,
) -> None:
    """Solve a session: camera pose, board pose, square size, with error bars."""
    from armcal.capture.cli.summary import print_summary
    from armcal.capture.workflows.offline import SolveRequest, solve_session

    frames = {"base": base_frame, "flange": flange_frame, "tcp": tcp_frame,
              "camera_link": camera_link_frame, "camera_optical": camera_frame,
              "board": board_frame, "link_to_optical": link_to_optical}
    request = SolveRequest(cost=cost, fix_square_size=fix_square_size,
                           refine_intrinsics=refine_intrinsics, n_bootstrap=n_bootstrap,
                           seed=seed, workers=workers, robot_model=robot_model,
                           robot_sigma_mm=robot_sigma_mm, robot_sigma_deg=robot_sigma_deg,
                           estimate_robot_sigma=estimate_robot_sigma,
                           square_size_tolerance=square_tolerance, folds=folds,
                           pose_model=pose_model, bootstrap_method=bootstrap_method, out=out,
                           frame_config=config, frame_options=frames)
    target = request.target(session_dir)
    if Path(session_dir).is_dir():   # a missing session is named first (exit 2)
        _check_writable(target)
    outcome = solve_session(session_dir, request, TerminalUI())
    print_summary(outcome.calibration)
    say(f"wrote {outcome.written_to}")
    verdict = outcome.calibration.verdict
    if verdict is not None and verdict.needs_attention:
        from armcal.core.errors import NeedsAttention

        raise NeedsAttention(f"{outcome.written_to}: " + "; ".join(verdict.reasons))


def _check_writable(target: Path) -> None:
    """Fail before the solve, not after it, when ``target``'s folder is missing, read-only or
    not ours to write (the OS error, naming ``target``: exit 1 one line)."""
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=target.parent if str(target.parent) else "."):
            pass
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(target)) from None
