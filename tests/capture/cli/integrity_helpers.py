"""Helpers of the issue-12 CLI tests: run a command and check its one line; export a session as
a folder of images and a pose CSV (what a user re-imports)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import yaml
from typer.testing import CliRunner

from armcal.capture.cli.app import app
from armcal.capture.store.session import load_session
from armcal.core.transforms import ur_pose_of

runner = CliRunner()
HEADER = "image,x,y,z,rx,ry,rz"


def run(*args) -> tuple[int, str]:
    """Exit code and output (stdout and stderr) of ``armcal ARGS`` in this process."""
    result = runner.invoke(app, [str(a) for a in args])
    return result.exit_code, result.output


def run_main(*args, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m armcal ARGS`` in a subprocess, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "armcal", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, check=False)


def first_error(output: str) -> str:
    """The single ``error:`` line of a failed command (asserting there is exactly one and no
    traceback)."""
    assert "Traceback" not in output, output
    errors = [line for line in output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, output
    return errors[0]


def export_session(session_dir: Path, out: Path, fmt: str = "png", rows=None) -> Path:
    """``out/images/0000.png ...``, ``out/poses.csv`` (full precision) and ``out/board.yaml``
    from a session; ``fmt``: png (the same files), png9 (re-encoded PNG) or jpg (a lossy
    re-save); ``rows(names, poses) -> rows`` may reorder the pose rows."""
    session = load_session(session_dir)
    (out / "images").mkdir(parents=True, exist_ok=True)
    names, poses = [], []
    for frame in session.frames:
        name = f"{frame.index - 1:04d}.{fmt}"
        if fmt == "png":
            shutil.copyfile(session.image_path(frame), out / "images" / name)
        elif fmt == "png9":                 # the same picture, encoded again: other bytes
            name = name.replace(".png9", ".png")
            cv2.imwrite(str(out / "images" / name), session.read_image(frame),
                        [cv2.IMWRITE_PNG_COMPRESSION, 9])
        else:
            cv2.imwrite(str(out / "images" / name), session.read_image(frame),
                        [cv2.IMWRITE_JPEG_QUALITY, 90])
        names.append(name)
        poses.append(",".join(repr(float(v)) for v in ur_pose_of(frame.T_base_tcp)))
    pairs = list(zip(names, poses)) if rows is None else rows(names, poses)
    write_csv(out / "poses.csv", [f"{n},{p}" for n, p in pairs])
    (out / "board.yaml").write_text(yaml.safe_dump(session.header.board.to_dict()))
    return out


def write_csv(path: Path, rows: list[str], header: str = HEADER) -> Path:
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def import_into(exported: Path, out: Path, poses: str = "poses.csv", board: str = "board.yaml"):
    return run("import", exported / "images", "--poses", exported / poses, "--board",
               exported / board, "--out", out)


def copy_session(session: Path, to: Path) -> Path:
    """A copy of a session folder without its calibration and report."""
    return shutil.copytree(session, to, ignore=shutil.ignore_patterns("calibration.yaml",
                                                                     "report"))
