"""Issue 12, bad inputs at the command line: every one is one plain line and the right exit
code, found fast, and never read from outside its folder (import paths, duplicates, limits,
the off-by-one board, markup in messages, and the careless user's usual slips)."""

from __future__ import annotations

import shutil
import time

import numpy as np
import pytest
import yaml

from armcal.capture.store.session import encode_png, load_session

from .integrity_helpers import (
    HEADER,
    export_session,
    first_error,
    import_into,
    run,
    run_main,
    write_csv,
)


@pytest.fixture(scope="module")
def exported(rendered_session, tmp_path_factory):
    """The rendered session as a user's folder: images/0000.png ..., poses.csv, board.yaml."""
    return export_session(rendered_session, tmp_path_factory.mktemp("exported"))


@pytest.fixture
def folder(exported, tmp_path):
    """A private copy of ``exported`` to break."""
    return shutil.copytree(exported, tmp_path / "user")


def _rows(folder) -> list[str]:
    return (folder / "poses.csv").read_text().splitlines()[1:]


def _with_image(row: str, name: str) -> str:
    return name + row[row.index(","):]


# ---- image paths in the CSV ------------------------------------------------------------------

@pytest.mark.parametrize("case,first,second,expected", [
    ("absolute path", "/etc/hostname", None, "must be a path relative to"),
    ("../ out of the folder", "../../outside.png", None, "points outside"),
    ("./x and x// name one file", "./images/0000.png", "images//0000.png",
     "is the file ./images/0000.png already paired at"),
    ("one picture under two names", None, "images/0000.png", "has the same content as"),
])
def test_csv_image_paths_stay_inside_the_folder(folder, tmp_path, case, first, second, expected):
    (tmp_path / "outside.png").write_bytes((folder / "images" / "0000.png").read_bytes())
    (folder / "images" / "images").mkdir()
    shutil.copyfile(folder / "images" / "0000.png", folder / "images" / "images" / "0000.png")
    rows = _rows(folder)
    if first is not None:
        rows[0] = _with_image(rows[0], first)
    if second is not None:
        rows[1] = _with_image(rows[1], second)
    write_csv(folder / "poses.csv", rows)
    code, output = import_into(folder, tmp_path / "s")
    assert code == 2, output
    assert expected in first_error(output) and "poses.csv line" in first_error(output)
    assert not (tmp_path / "s").exists()


def test_an_image_without_a_pose_row_is_warned_about(folder, tmp_path):
    write_csv(folder / "poses.csv", _rows(folder)[:-2])       # 0012.png and 0013.png unpaired
    code, output = import_into(folder, tmp_path / "s")
    assert code == 0, output
    assert ("warning: 2 image file(s) in" in output and "have no row in poses.csv and were not "
            "imported: 0012.png, 0013.png" in output)
    assert len(load_session(tmp_path / "s").frames) == 12


def test_a_zero_byte_image_is_one_line_exit_2(folder, tmp_path):
    (folder / "images" / "0003.png").write_bytes(b"")
    code, output = import_into(folder, tmp_path / "s")
    assert code == 2
    assert "poses.csv line 5: image" in first_error(output) and "is empty (0 bytes)" in output


def test_a_damaged_png_at_import_is_one_line_with_libpng_folded_in(folder, tmp_path):
    data = (folder / "images" / "0003.png").read_bytes()
    (folder / "images" / "0003.png").write_bytes(data[: len(data) // 3])
    result = run_main("import", folder / "images", "--poses", folder / "poses.csv", "--board",
                      folder / "board.yaml", "--out", tmp_path / "s")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "libpng" in lines[0], lines


# ---- sizes and structure -----------------------------------------------------------------------

def test_an_alias_bomb_as_inner_corners_fails_fast(folder, tmp_path):
    lines = ["a0: &a0 [9, 9, 9, 9, 9, 9, 9, 9, 9, 9]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 9)]
    (folder / "bomb.yaml").write_text("\n".join(lines) + "\ntype: checkerboard\n"
                                      "square_size: 0.025\ninner_corners: *a8\n")
    start = time.monotonic()
    code, output = import_into(folder, tmp_path / "s", board="bomb.yaml")
    assert time.monotonic() - start < 5 and code == 2
    line = first_error(output)
    assert "bomb.yaml: the board file expands to more than 10000 values" in line
    assert len(line) < 300                                     # the expansion is never printed


def test_a_23_mb_board_file_is_refused_at_once(folder, tmp_path):
    with open(folder / "huge.yaml", "w") as fh:
        fh.write("type: checkerboard\nsquare_size: 0.025\ninner_corners: [9, 6]\nnotes: [")
        fh.write("0123456789, " * 2_000_000 + "0]\n")
    start = time.monotonic()
    code, output = import_into(folder, tmp_path / "s", board="huge.yaml")
    assert time.monotonic() - start < 5 and code == 2
    assert "huge.yaml: board file is 22.9 MB, more than the 64 kB" in first_error(output)


def test_a_long_value_in_a_message_is_cut(folder, tmp_path):
    values = ", ".join(["9"] * 3000)
    (folder / "long.yaml").write_text(f"type: checkerboard\nsquare_size: 0.025\n"
                                      f"inner_corners: [{values}]\n")
    code, output = import_into(folder, tmp_path / "s", board="long.yaml")
    line = first_error(output)
    assert code == 2 and "[columns, rows]" in line
    assert len(line) < 1100 and "more characters)" in line


# ---- the off-by-one board ----------------------------------------------------------------------

def test_inner_corners_given_as_squares_are_named_at_import_in_seconds(folder, tmp_path):
    (folder / "squares.yaml").write_text("type: checkerboard\ninner_corners: [10, 7]\n"
                                         "square_size: 0.025\n")
    start = time.monotonic()
    code, output = import_into(folder, tmp_path / "s", board="squares.yaml")
    assert time.monotonic() - start < 20 and code == 2
    line = first_error(output)
    assert "no 10x7 checkerboard in 0000.png, 0001.png" in line
    assert "(that is the number of squares)" in line and "inner_corners: [9, 6]" in line


def test_inner_corners_given_as_squares_are_named_by_detect_in_seconds(rendered_session,
                                                                       tmp_path):
    session = shutil.copytree(rendered_session, tmp_path / "s",
                              ignore=shutil.ignore_patterns("cache", "calibration.yaml"))
    header = session / "session.yaml"
    header.write_text(header.read_text().replace("inner_corners: [9, 6]",
                                                 "inner_corners: [10, 7]"))
    start = time.monotonic()
    code, output = run("detect", session)
    assert time.monotonic() - start < 20 and code == 2
    assert "session.yaml: no 10x7 checkerboard in frame f0001" in first_error(output)
    assert "inner_corners: [9, 6]" in output


# ---- rich markup never eats text -------------------------------------------------------------

@pytest.fixture(scope="module")
def bad_board_session(rendered_session, tmp_path_factory):
    session = shutil.copytree(rendered_session, tmp_path_factory.mktemp("bad") / "s",
                              ignore=shutil.ignore_patterns("cache", "calibration.yaml"))
    header = session / "session.yaml"
    header.write_text(header.read_text().replace("inner_corners: [9, 6]", "inner_corners: [9]"))
    return session


@pytest.mark.parametrize("command", ["import", "detect", "intrinsics", "solve", "validate",
                                     "report", "check", "plan", "capture"])
def test_brackets_in_messages_are_printed_verbatim(command, bad_board_session, folder, tmp_path,
                                                   request):
    (folder / "bad.yaml").write_text("type: checkerboard\ninner_corners: [9]\n"
                                     "square_size: 0.025\n")
    cell = tmp_path / "cell.yaml"
    cell.write_text(yaml.safe_dump({"setup": "eye-to-hand", "board": {
        "type": "checkerboard", "inner_corners": [9], "square_size": 0.025}}))
    args = {"import": ["import", folder / "images", "--poses", folder / "poses.csv", "--board",
                       folder / "bad.yaml", "--out", tmp_path / "s"],
            "validate": ["validate", request.getfixturevalue("solved") if command ==
                         "validate" else None, bad_board_session],
            "check": ["check", "--config", cell], "plan": ["plan", "--config", cell],
            "capture": ["capture", "--config", cell, "--out", tmp_path / "c", "--yes"]}.get(
        command, [command, bad_board_session])
    code, output = run(*args)
    assert code == 2, output
    assert "'inner_corners' must be a list of two integers [columns, rows], got [9]" in \
        first_error(output)


# ---- five more slips a careless user makes -----------------------------------------------------

def test_validate_with_the_arguments_swapped_says_so(rendered_session, tmp_path):
    (tmp_path / "calibration.yaml").write_text("setup: eye-to-hand\n")
    code, output = run("validate", rendered_session, tmp_path / "calibration.yaml")
    assert code == 2
    assert "the arguments look swapped; the calibration file comes first" in first_error(output)


def test_the_folder_above_a_session_points_to_it(rendered_session):
    code, output = run("solve", rendered_session.parent)
    assert code == 2
    line = first_error(output)
    assert "session header not found (not a session folder); it holds a session: " in line
    assert str(rendered_session) in line


def test_a_csv_saved_with_semicolons_says_so(folder, tmp_path):
    rows = [r.replace(",", ";") for r in _rows(folder)]
    write_csv(folder / "poses.csv", rows, header=HEADER.replace(",", ";"))
    code, output = import_into(folder, tmp_path / "s")
    assert code == 2
    assert "the columns are separated by ';': save the CSV with commas" in first_error(output)


def test_solve_into_a_folder_that_does_not_exist_is_one_line(rendered_session, tmp_path,
                                                             monkeypatch):
    import armcal.capture.workflows.offline as offline

    def must_not_run(*args, **kwargs):
        raise AssertionError("solved before checking the output folder")

    monkeypatch.setattr(offline, "solve_session", must_not_run)
    target = tmp_path / "no" / "such" / "folder" / "calibration.yaml"
    code, output = run("solve", rendered_session, "-o", target, "--bootstrap", "0", "--folds",
                       "0")
    assert code == 1
    assert first_error(output) == f"error: {target}: no such file or folder (was it moved or " \
                                  "deleted meanwhile?)"


def test_an_image_claiming_gigapixels_is_refused_before_decoding(folder, tmp_path):
    png = bytearray(encode_png(np.zeros((8, 8), np.uint8)))
    png[16:24] = (100_000).to_bytes(4, "big") + (80_000).to_bytes(4, "big")
    (folder / "images" / "0005.png").write_bytes(bytes(png))
    start = time.monotonic()
    code, output = import_into(folder, tmp_path / "s")
    assert time.monotonic() - start < 20 and code == 2
    assert "claims 100000x80000 pixels, more than the 100 megapixels" in first_error(output)
