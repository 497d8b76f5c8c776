"""Fixtures of the CLI tests."""

from __future__ import annotations

import pytest

from .integrity_helpers import run


@pytest.fixture(scope="module")
def solved(rendered_session, tmp_path_factory):
    """The calibration of the rendered session (fast solve)."""
    out = tmp_path_factory.mktemp("solved") / "calibration.yaml"
    code, output = run("solve", rendered_session, "-o", out, "--bootstrap", "0", "--folds", "0")
    assert code == 0, output
    return out
