"""``armcal import``: the three pose formats, pairing, every bad-input case (exit 2, one line)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.io
from typer.testing import CliRunner

from armcal.capture.cli.app import app
from armcal.capture.store.session import load_session
from armcal.core.transforms import T_from_ur_pose, ur_pose_of

runner = CliRunner()
N = 5


def _poses() -> list[np.ndarray]:
    return [T_from_ur_pose([0.5 + 0.02 * k, -0.1 * k, 0.4, 0.2 * k, 2.9, -0.1]) for k in range(N)]


@pytest.fixture
def cell(tmp_path) -> Path:
    """A folder with N images (named so that natural order differs from text order), a board."""
    images = tmp_path / "images"
    images.mkdir()
    for k in range(N):
        img = np.full((30, 40), 20 * k, np.uint8)
        cv2.imwrite(str(images / f"im_{(k + 1) * 5 if k else 1}.png"), img)  # im_1, im_10, ...
    (images / "notes.txt").write_text("not an image")
    (tmp_path / "board.yaml").write_text("type: checkerboard\ninner_corners: [9, 6]\n"
                                         "square_size: 0.025\n")
    return tmp_path


def _image_names(cell: Path) -> list[str]:
    return ["im_1.png", "im_10.png", "im_15.png", "im_20.png", "im_25.png"][:N]


def _csv(cell: Path, rows: list[list] | None = None, header="image,x,y,z,rx,ry,rz") -> Path:
    if rows is None:
        rows = [[name, *ur_pose_of(T)] for name, T in zip(_image_names(cell), _poses())]
    path = cell / "poses.csv"
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


def _txt(cell: Path, mats: list[np.ndarray] | None = None) -> Path:
    mats = _poses() if mats is None else mats
    path = cell / "poses.txt"
    path.write_text("\n".join("\t".join(f"{v:.12g}" for v in m.reshape(16)) for m in mats) + "\n")
    return path


def _run(cell: Path, poses: Path, *extra: str):
    return runner.invoke(app, ["import", str(cell / "images"), "--poses", str(poses),
                               "--board", str(cell / "board.yaml"), "--out", str(cell / "out"),
                               *extra])


def _check_imported(cell: Path, setup: str = "eye-to-hand") -> None:
    session = load_session(cell / "out")
    assert session.header.setup == setup
    assert len(session.frames) == N
    for k, frame in enumerate(session.frames):
        np.testing.assert_allclose(frame.T_base_tcp, _poses()[k], atol=1e-9)
        # the k-th pose is paired with the k-th image in natural order (brightness 20 k)
        assert int(session.read_image(frame)[0, 0]) == 20 * k


def test_import_csv(cell):
    result = _run(cell, _csv(cell), "--setup", "eye-in-hand")
    assert result.exit_code == 0, result.output
    _check_imported(cell, "eye-in-hand")


def test_import_csv_rows_name_their_image_in_any_order(cell):
    rows = [[name, *ur_pose_of(T)] for name, T in zip(_image_names(cell), _poses())]
    result = _run(cell, _csv(cell, rows[::-1]))
    assert result.exit_code == 0, result.output
    session = load_session(cell / "out")
    np.testing.assert_allclose(session.frames[0].T_base_tcp, _poses()[-1], atol=1e-9)
    assert int(session.read_image(session.frames[0])[0, 0]) == 20 * (N - 1)


def test_the_original_image_name_is_a_field_of_the_frame(cell):
    """Each frame record names its original image file (``image_name``) apart from where its
    pose came from (``source``: file and line)."""
    result = _run(cell, _txt(cell))
    assert result.exit_code == 0, result.output
    session = load_session(cell / "out")
    assert [f.image_name for f in session.frames] == _image_names(cell)
    assert [f.source for f in session.frames] == [f"{cell / 'poses.txt'} line {k}"
                                                  for k in range(1, N + 1)]


def test_import_matrix_text_pairs_in_natural_order(cell):
    result = _run(cell, _txt(cell))
    assert result.exit_code == 0, result.output
    _check_imported(cell)


@pytest.mark.parametrize("layout", ["4x4xN", "Nx16"])
def test_import_mat(cell, layout):
    mats = np.stack(_poses())
    array = np.moveaxis(mats, 0, 2) if layout == "4x4xN" else mats.reshape(N, 16)
    scipy.io.savemat(cell / "poses.mat", {"handposes": array})
    result = _run(cell, cell / "poses.mat")
    assert result.exit_code == 0, result.output
    _check_imported(cell)


def _assert_bad(result, *fragments: str) -> None:
    assert result.exit_code == 2, result.output
    text = result.output.strip()
    assert "Traceback" not in text
    assert len(text.splitlines()) == 1, f"expected one line, got:\n{text}"
    for fragment in fragments:
        assert fragment in text, f"{fragment!r} not in {text!r}"


def _assert_nothing_written(cell: Path) -> None:
    assert not (cell / "out").exists()
    assert not [p for p in cell.iterdir() if "importing" in p.name]


def test_count_mismatch(cell):
    _assert_bad(_run(cell, _txt(cell, _poses()[:-1])), "4 poses but 5 image files")
    _assert_nothing_written(cell)


def test_missing_image(cell):
    rows = [[name, *ur_pose_of(T)] for name, T in zip(_image_names(cell), _poses())]
    rows[2][0] = "im_99.png"
    _assert_bad(_run(cell, _csv(cell, rows)), "poses.csv line 4", "im_99.png not found")
    _assert_nothing_written(cell)


def test_wrong_columns(cell):
    _assert_bad(_run(cell, _csv(cell, header="image,x,y,z,qx,qy,qz")), "poses.csv line 1",
                "expected 'image,x,y,z,rx,ry,rz'")
    _assert_nothing_written(cell)


def test_nan(cell):
    rows = [[name, *ur_pose_of(T)] for name, T in zip(_image_names(cell), _poses())]
    rows[1][3] = "nan"
    _assert_bad(_run(cell, _csv(cell, rows)), "poses.csv line 3", "column 'z'")
    mats = _poses()
    mats[3] = mats[3].copy()
    mats[3][0, 3] = np.nan
    _assert_bad(_run(cell, _txt(cell, mats)), "poses.txt line 4", "finite number")
    _assert_nothing_written(cell)


def test_non_orthonormal_rotation(cell):
    mats = _poses()
    mats[2] = mats[2].copy()
    mats[2][:3, :3] *= 1.05
    _assert_bad(_run(cell, _txt(cell, mats)), "poses.txt line 3", "not orthonormal")
    _assert_nothing_written(cell)


def test_millimetres(cell):
    mats = [m.copy() for m in _poses()]
    for m in mats:
        m[:3, 3] *= 1000
    _assert_bad(_run(cell, _txt(cell, mats)), "poses.txt line 1", "looks like millimetres")
    rows = [[name, *(ur_pose_of(T) * [1000, 1000, 1000, 1, 1, 1])]
            for name, T in zip(_image_names(cell), _poses())]
    _assert_bad(_run(cell, _csv(cell, rows)), "poses.csv line 2", "looks like millimetres")
    _assert_nothing_written(cell)


def test_degrees_instead_of_rotation_vector(cell):
    rows = [[name, *ur_pose_of(T)] for name, T in zip(_image_names(cell), _poses())]
    rows[0][4:7] = [170.0, 5.0, 90.0]
    _assert_bad(_run(cell, _csv(cell, rows)), "poses.csv line 2", "rotation vector")


def test_wrong_number_of_values_per_line(cell):
    path = _txt(cell)
    lines = path.read_text().splitlines()
    lines[1] = " ".join(lines[1].split()[:12])
    path.write_text("\n".join(lines) + "\n")
    _assert_bad(_run(cell, path), "poses.txt line 2", "12 numbers, expected 16")


def test_bad_board_and_setup_and_existing_out(cell):
    (cell / "board.yaml").write_text("type: checkerboard\ninner_corners: [9, 6]\n"
                                     "square_size: 25\n")
    _assert_bad(_run(cell, _txt(cell)), "board.yaml", "looks like millimetres")
    (cell / "board.yaml").write_text("type: checkerboard\ninner_corners: [9, 6]\n"
                                     "square_size: 0.025\n")
    _assert_bad(_run(cell, _txt(cell), "--setup", "hand-to-eye"), "--setup must be one of")
    (cell / "out").mkdir()
    (cell / "out" / "x").write_text("keep me")
    _assert_bad(_run(cell, _txt(cell)), "already exists")
    assert (cell / "out" / "x").read_text() == "keep me"


def test_unreadable_image_is_named(cell):
    (cell / "images" / "im_15.png").write_bytes(b"not a png")
    _assert_bad(_run(cell, _txt(cell)), "poses.txt line 3", "cannot decode image")
    _assert_nothing_written(cell)


def test_mat_without_pose_array(cell):
    scipy.io.savemat(cell / "poses.mat", {"something": np.zeros((3, 3))})
    _assert_bad(_run(cell, cell / "poses.mat"), "poses.mat", "expected exactly one 4x4xN array")


def test_imported_frames_are_verified_from_the_import_s_own_hashes(cell, monkeypatch):
    """The import records each frame file it wrote as verified (the sha256 of the bytes it
    wrote, the file's stat): the first load hashes nothing again, and a frame changed after the
    import is still hashed and refused."""
    import armcal.capture.store.verify as verify
    from armcal.core.errors import InputError

    assert _run(cell, _csv(cell)).exit_code == 0
    hashed = []
    real = verify.file_sha256
    monkeypatch.setattr(verify, "file_sha256", lambda path: hashed.append(path) or real(path))
    session = load_session(cell / "out")
    assert hashed == [] and len(session.frames) == N
    changed = cell / "out" / session.frames[2].image
    data = bytearray(changed.read_bytes())
    data[-20] ^= 0xFF                                        # inside the PNG's last chunks
    changed.write_bytes(bytes(data))
    with pytest.raises(InputError, match=f"frame {session.frames[2].id} does not match"):
        load_session(cell / "out")
    assert [Path(p).resolve() for p in hashed] == [changed.resolve()]


def test_a_staging_folder_being_set_up_is_not_taken_for_a_dead_import(tmp_path):
    """An import starts its workers before it writes its process marker: a marker-less staging
    folder younger than FRESH_STAGING_S belongs to an import starting now and is kept; an old
    one (an import killed before it wrote the marker) is removed with a warning."""
    import os
    import time

    from armcal.capture.store.importer import FRESH_STAGING_S, remove_stale_staging

    out = tmp_path / "s"
    fresh = tmp_path / ".s.importing-fresh"
    old = tmp_path / ".s.importing-old"
    for folder in (fresh, old):
        (folder / "session").mkdir(parents=True)
    past = time.time() - FRESH_STAGING_S - 5
    os.utime(old, (past, past))
    warnings: list[str] = []
    remove_stale_staging(out, warnings)
    assert fresh.is_dir() and not old.exists()
    assert warnings == [f"removed {old}, left by an import that was interrupted"]
