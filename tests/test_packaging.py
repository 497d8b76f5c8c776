"""The packaging in ``pyproject.toml`` matches the tree: one import package, ``armcal``, mapped
onto the repository root (the root ``__init__.py``), every folder with an ``__init__.py`` listed
as its subpackage, the package data globs matching the configs, and ``import armcal`` cheap."""

from __future__ import annotations

import fnmatch
import subprocess
import sys
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib" if sys.version_info >= (3, 11) else "tomli")

REPO = Path(__file__).resolve().parents[1]
#: Folders of the repository that are not installed.
NOT_INSTALLED = {"tests", "bench", "docs", "build", "dist"}


def _setuptools() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"][
        "setuptools"]


def _package_folders() -> dict[str, Path]:
    """Import name -> folder, for the root and every folder below it with an ``__init__.py``
    (outside the folders that are not installed)."""
    found = {"armcal": REPO}
    for init in sorted(REPO.rglob("__init__.py")):
        rel = init.parent.relative_to(REPO)
        if not rel.parts or rel.parts[0] in NOT_INSTALLED or any(
                part.startswith(".") or part.endswith(".egg-info") for part in rel.parts):
            continue
        found[".".join(["armcal", *rel.parts])] = init.parent
    return found


def test_armcal_is_mapped_onto_the_repository_root():
    assert _setuptools()["package-dir"] == {"armcal": "."}
    assert (REPO / "__init__.py").is_file(), "the root __init__.py is the armcal package"


def test_every_folder_with_an_init_is_a_listed_package():
    listed = set(_setuptools()["packages"])
    folders = set(_package_folders())
    assert folders - listed == set(), "folders with an __init__.py missing from packages"
    assert listed - folders == set(), "packages listed without a folder and __init__.py"


def test_no_folder_of_modules_lacks_its_init():
    """A folder of .py files without an ``__init__.py`` inside a package would be left out of
    the wheel (setuptools lists packages, not folders)."""
    packages = set(_package_folders().values())
    loose = sorted(str(folder.relative_to(REPO)) for folder in
                   {path.parent for path in REPO.rglob("*.py")}
                   if folder not in packages and folder.parent in packages
                   and folder.relative_to(REPO).parts[0] not in NOT_INSTALLED
                   and not any(part.startswith(".") for part in folder.relative_to(REPO).parts))
    assert not loose, f"folders of modules without an __init__.py: {loose}"


def test_package_data_globs_match_the_configs():
    """Every YAML in configs/ is installed by a glob, and every glob installs something."""
    data = _setuptools()["package-data"]
    assert set(data) == {"armcal.configs"}
    globs = data["armcal.configs"]
    configs = REPO / "configs"
    files = sorted(str(p.relative_to(configs)) for p in configs.rglob("*.yaml"))
    assert files, "no configs found"
    unmatched = [f for f in files if not any(fnmatch.fnmatch(f, g) and
                                             f.count("/") == g.count("/") for g in globs)]
    assert not unmatched, f"configs no package-data glob installs: {unmatched}"
    idle = [g for g in globs if not list(configs.glob(g))]
    assert not idle, f"package-data globs that match nothing: {idle}"


def test_import_armcal_is_cheap_and_its_surface_resolves():
    """``import armcal`` runs the root ``__init__.py`` and loads none of numpy, scipy or OpenCV;
    every name of its curated surface then resolves to the object its module defines."""
    probe = ("import sys, armcal; heavy = sorted(m for m in sys.modules if m.split('.')[0] in "
             "('numpy', 'scipy', 'cv2', 'typer', 'pydantic')); print(armcal.__file__); "
             "print(heavy)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120, check=True, cwd="/")
    file, heavy = out.stdout.splitlines()
    assert Path(file) == REPO / "__init__.py"
    assert heavy == "[]"

    import importlib

    import armcal

    for name, module in armcal.SURFACE.items():
        assert getattr(armcal, name) is getattr(importlib.import_module(module), name), name
    assert isinstance(armcal.__version__, str) and armcal.__version__
    assert set(armcal.__all__) == {"__version__", *armcal.SURFACE}
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        armcal.nothing_here  # noqa: B018
