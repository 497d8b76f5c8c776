"""Dependency direction (design.md section 2), checked on the source's import statements.

- solver imports neither capture nor drivers (pure math);
- drivers does not import capture;
- capture reaches hardware libraries (ur_rtde, cv2.VideoCapture) only through drivers: no module of
  capture imports rtde_* or calls VideoCapture, and only capture/cli*.py import concrete drivers.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HARDWARE = {"rtde_control", "rtde_receive", "rtde_io", "dashboard_client"}
CONCRETE_DRIVERS = {"drivers.ur", "drivers.v4l2", "drivers.sim"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _modules(package: str) -> list[Path]:
    files = sorted((REPO / package).rglob("*.py"))
    assert files, f"no modules found in {package}/"
    return files


def _top(name: str) -> str:
    return name.split(".")[0]


def test_solver_is_pure():
    for path in _modules("solver"):
        bad = {n for n in _imports(path) if _top(n) in ("capture", "drivers")}
        assert not bad, f"{path.relative_to(REPO)} imports {sorted(bad)}"


def test_drivers_do_not_import_capture():
    for path in _modules("drivers"):
        bad = {n for n in _imports(path) if _top(n) == "capture"}
        assert not bad, f"{path.relative_to(REPO)} imports {sorted(bad)}"


def test_capture_goes_through_driver_protocols():
    for path in _modules("capture"):
        names = _imports(path)
        hardware = {n for n in names if _top(n) in HARDWARE}
        assert not hardware, f"{path.relative_to(REPO)} imports {sorted(hardware)}"
        assert "VideoCapture(" not in path.read_text(), f"{path.relative_to(REPO)} opens a camera"
        if not path.name.startswith("cli"):
            concrete = {n for n in names
                        if any(n == d or n.startswith(d + ".") for d in CONCRETE_DRIVERS)}
            assert not concrete, (f"{path.relative_to(REPO)} imports concrete drivers "
                                  f"{sorted(concrete)}; only the CLI chooses drivers")


def test_the_check_sees_imports():
    """Guard against a checker that passes because it parses nothing."""
    assert "solver.errors" in _imports(REPO / "capture" / "session.py")
