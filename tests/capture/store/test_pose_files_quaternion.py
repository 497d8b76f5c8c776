"""Pose files with quaternions (``x y z qx qy qz qw``, or ``qw`` first by header or order): read
back to the poses written, with the checks of the other pose files (numbers, unit length, units,
line numbers), and through ``armcal import`` paired with the images they name."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from armcal.capture.cli.app import app
from armcal.capture.store.pose_files import read_poses
from armcal.capture.store.session import load_session
from armcal.core.errors import InputError

runner = CliRunner()
N = 4


def _poses() -> list[np.ndarray]:
    out = []
    for k, R in enumerate(Rotation.random(N, random_state=np.random.default_rng(5))):
        T = np.eye(4)
        T[:3, :3] = R.as_matrix()
        T[:3, 3] = [0.4 + 0.05 * k, -0.2, 0.3 + 0.01 * k]
        out.append(T)
    return out


def _row(T: np.ndarray, order: str) -> list[float]:
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    q = [x, y, z, w] if order == "xyzw" else [w, x, y, z]
    return [float(v) for v in (*T[:3, 3], *q)]


def _check(entries, poses):
    assert len(entries) == len(poses)
    for entry, T in zip(entries, poses):
        np.testing.assert_allclose(entry.T_base_tcp, T, atol=1e-12)


@pytest.mark.parametrize("order", ["xyzw", "wxyz"])
def test_csv_header_names_the_order(tmp_path, order):
    cols = "qx,qy,qz,qw" if order == "xyzw" else "qw,qx,qy,qz"
    lines = [f"image,x,y,z,{cols}"] + [",".join([f"im_{k}.png"] + [repr(v) for v in _row(T, order)])
                                       for k, T in enumerate(_poses())]
    path = tmp_path / "poses.csv"
    path.write_text("\n".join(lines) + "\n")
    entries = read_poses(path)
    _check(entries, _poses())
    assert [e.image for e in entries] == [f"im_{k}.png" for k in range(N)]
    assert entries[2].where == f"{path} line 4"


def test_text_default_order_header_and_flag(tmp_path):
    xyzw = tmp_path / "xyzw.txt"
    xyzw.write_text("# x y z qx qy qz qw from tf\n" + "\n".join(
        " ".join(repr(v) for v in _row(T, "xyzw")) for T in _poses()) + "\n")
    _check(read_poses(xyzw), _poses())
    wxyz_rows = "\n".join(" ".join(repr(v) for v in _row(T, "wxyz")) for T in _poses()) + "\n"
    headed = tmp_path / "headed.txt"
    headed.write_text("x y z qw qx qy qz\n" + wxyz_rows)
    _check(read_poses(headed), _poses())
    flagged = tmp_path / "flagged.txt"
    flagged.write_text(wxyz_rows)
    _check(read_poses(flagged, quaternion_order="wxyz"), _poses())
    # the same numbers read in the default order are other rotations (or not unit): never equal
    try:
        wrong = read_poses(flagged)
    except InputError:
        return
    assert not all(np.allclose(e.T_base_tcp, T) for e, T in zip(wrong, _poses()))


@pytest.mark.parametrize("content, message", [
    ("0.5 0.1 0.3 0 0 0 2\n", r"q\.txt line 1: quaternion \(qx qy qz qw\) has length 2\.0000"),
    ("0.5 0.1 0.3 0 0 0 1\n0.5 0.1 0.3 0 0 1\n", r"line 2: 6 numbers, expected 7"),
    ("0.5 0.1 nan 0 0 0 1\n", r"line 1: column 'value 3' is 'nan', expected a finite number"),
    ("500 100 300 0 0 0 1\n", r"looks like millimetres"),
    ("0.5 0.1 0.3 0 0 0 1\nx y z qw qx qy qz\n", r"line 2: a header naming the order wxyz"),
    ("# nothing\n", None),
])
def test_bad_quaternion_text_names_file_and_line(tmp_path, content, message):
    path = tmp_path / "q.txt"
    path.write_text(content)
    if message is None:  # no poses at all: the 4x4 reader's message (nothing says quaternion)
        with pytest.raises(InputError, match="no poses found"):
            read_poses(path)
        return
    with pytest.raises(InputError, match=message):
        read_poses(path)


def test_bad_csv_header_lists_the_accepted_ones(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("image,x,y,z,qx,qy,qz\nim.png,0,0,0,0,0,0\n")
    with pytest.raises(InputError, match=r"image,x,y,z,qx,qy,qz,qw.*image,x,y,z,qw,qx,qy,qz"):
        read_poses(path)


def test_import_pairs_a_quaternion_csv_with_its_images(tmp_path: Path):
    images = tmp_path / "images"
    images.mkdir()
    names = [f"im_{k}.png" for k in range(N)]
    for k, name in enumerate(names):
        cv2.imwrite(str(images / name), np.full((30, 40), 30 * k, np.uint8))
    (tmp_path / "board.yaml").write_text("type: checkerboard\ninner_corners: [9, 6]\n"
                                         "square_size: 0.025\n")
    rows = [",".join([name] + [repr(v) for v in _row(T, "wxyz")])
            for name, T in zip(names[::-1], _poses()[::-1])]  # rows in another order
    poses = tmp_path / "poses.csv"
    poses.write_text("image,x,y,z,qw,qx,qy,qz\n" + "\n".join(rows) + "\n")
    result = runner.invoke(app, ["import", str(images), "--poses", str(poses), "--board",
                                 str(tmp_path / "board.yaml"), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    session = load_session(tmp_path / "out")
    by_name = {f.image_name: f for f in session.frames}
    for name, T in zip(names, _poses()):
        np.testing.assert_allclose(by_name[name].T_base_tcp, T, atol=1e-9)
