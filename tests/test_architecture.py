"""The architecture, checked on the source's import statements (docs/design.md, "Layers").

Every module of the ``armcal`` package belongs to one layer; a module may import modules of its
own layer and of the layers below it, never above:

    core  <-  solver  <-  drivers  <-  capture.store  <-  capture.guided  <-  capture.workflows
          <-  capture.export  <-  capture.report  <-  capture.cli

- ``armcal.core`` (errors, transforms, frame chains) imports nothing of armcal;
- no import cycles between modules, lazy (function-level) imports included;
- hardware libraries (ur_rtde's modules, ``cv2.VideoCapture``) are used only inside
  ``armcal.drivers.ur`` and ``armcal.drivers.v4l2``;
- concrete drivers (the UR and V4L2 adapters, the simulated cell's factory) are chosen only by
  the CLI's composition root, ``armcal.capture.cli.devices``;
- ``armcal.capture.cli`` imports nothing of ``armcal.capture.store``: a command parses, calls a
  workflow, prints (``CLI_STORE_ALLOWED``: the composition root alone);
- ``armcal.capture.report`` only renders: of the workflows it imports only the data they gather
  for it (``armcal.capture.workflows.report_data``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = ("core", "solver", "drivers", "capture", "configs")
LAYERS = ("armcal.core", "armcal.solver", "armcal.drivers", "armcal.capture.store",
          "armcal.capture.guided", "armcal.capture.workflows", "armcal.capture.export",
          "armcal.capture.report", "armcal.capture.cli")
HARDWARE = {"rtde_control", "rtde_receive", "rtde_io", "dashboard_client"}
HARDWARE_HOMES = ("armcal.drivers.ur", "armcal.drivers.v4l2")
CONCRETE_DRIVERS = ("armcal.drivers.ur.arm", "armcal.drivers.v4l2.camera",
                    "armcal.drivers.sim.cell")
COMPOSITION_ROOT = "armcal.capture.cli.devices"
#: CLI modules that import the store: the composition root, which builds drivers from the cell
#: config's (store) types.
CLI_STORE_ALLOWED = ("armcal.capture.cli.devices",)
#: What the report may import of the workflows: the data gathered for it.
REPORT_WORKFLOWS = ("armcal.capture.workflows.report_data",)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(["armcal", *parts])


def _all_modules() -> dict[str, Path]:
    modules = {}
    for top in PACKAGE_DIRS:
        for path in sorted((REPO / top).rglob("*.py")):
            modules[_module_name(path)] = path
    return modules


MODULES = _all_modules()


def _imports(path: Path) -> set[str]:
    """Every absolute module name imported anywhere in the file (functions included); for
    ``from a.b import c`` that is ``a.b.c`` when it is a module of armcal, else ``a.b``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                names.add(full if full in MODULES else node.module)
    return names


GRAPH = {name: {n for n in _imports(path) if n in MODULES and n != name}
         for name, path in MODULES.items()}


def _layer(module: str) -> int | None:
    for rank, prefix in enumerate(LAYERS):
        if module == prefix or module.startswith(prefix + "."):
            return rank
    return None


def test_every_module_has_a_layer():
    loose = [m for m in MODULES if _layer(m) is None and not m.startswith("armcal.configs")
             and m not in ("armcal.capture",)]
    assert not loose, f"modules outside every layer: {loose}"


def test_imports_point_down_the_layers():
    bad = []
    for module, deps in GRAPH.items():
        own = _layer(module)
        if own is None:
            continue
        bad += [f"{module} -> {d}" for d in sorted(deps)
                if _layer(d) is not None and _layer(d) > own]
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def test_core_imports_nothing_of_armcal():
    for module in (m for m in MODULES if m.startswith("armcal.core")):
        outside = {d for d in GRAPH[module] if not d.startswith("armcal.core")}
        assert not outside, f"{module} imports {sorted(outside)}"


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    cycles = _cycles(GRAPH)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_check_finds_a_cycle():
    """Guard: the checker must see a planted cycle (a -> b -> c -> a)."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_hardware_libraries_only_in_their_adapters():
    for module, path in MODULES.items():
        if module.startswith(HARDWARE_HOMES):
            continue
        hardware = {n for n in _imports(path) if n.split(".")[0] in HARDWARE}
        assert not hardware, f"{module} imports {sorted(hardware)}"
        assert "VideoCapture(" not in path.read_text(), f"{module} opens a camera"


def test_only_the_composition_root_picks_concrete_drivers():
    for module in MODULES:
        if module == COMPOSITION_ROOT or module.startswith("armcal.drivers"):
            continue
        concrete = {d for d in GRAPH[module] if d in CONCRETE_DRIVERS}
        assert not concrete, (f"{module} imports concrete drivers {sorted(concrete)}; only "
                              f"{COMPOSITION_ROOT} chooses drivers")


def _imports_under(module: str, prefix: str) -> list[str]:
    return sorted(d for d in GRAPH[module] if d == prefix or d.startswith(prefix + "."))


def test_the_cli_imports_nothing_of_the_store():
    """Commands parse, call a workflow and print; what they need of the store (a config, a
    calibration file) a workflow gives them."""
    bad = [f"{module} -> {d}" for module in MODULES
           if module.startswith("armcal.capture.cli") and module not in CLI_STORE_ALLOWED
           for d in _imports_under(module, "armcal.capture.store")]
    assert not bad, "the CLI imports the store (give a workflow the function):\n" + "\n".join(bad)


def test_the_cli_allow_list_names_modules():
    assert set(CLI_STORE_ALLOWED) <= set(MODULES), set(CLI_STORE_ALLOWED) - set(MODULES)


def test_the_report_only_renders():
    """The report draws what a workflow gathered: it loads, detects and validates nothing."""
    bad = [f"{module} -> {d}" for module in MODULES if module.startswith("armcal.capture.report")
           for d in _imports_under(module, "armcal.capture.workflows")
           if d not in REPORT_WORKFLOWS]
    assert not bad, "the report imports workflows:\n" + "\n".join(bad)


def test_the_prefix_rules_see_imports():
    """Guard: the store's own imports are seen under its prefix (and only there)."""
    assert "armcal.capture.store.records" in _imports_under("armcal.capture.store.session",
                                                            "armcal.capture.store")
    assert not _imports_under("armcal.capture.store.session", "armcal.capture.cli")


def test_the_check_sees_imports():
    """Guard against a checker that passes because it parses nothing."""
    assert "armcal.core.errors" in GRAPH["armcal.capture.store.session"]
    assert "armcal.solver.detection.types" in GRAPH["armcal.solver.detection.cascade"]
    assert len(MODULES) > 60


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_are_small(module):
    lines = MODULES[module].read_text(encoding="utf-8").count("\n")
    assert lines <= 400, f"{module}: {lines} lines (split it by responsibility)"


def test_outer_layers_use_only_the_solvers_public_face():
    """``drivers`` and ``capture`` import ``armcal.solver`` itself (its SURFACE names), never
    its modules, but for the modules it gives whole (``armcal.solver.MODULES``)."""
    from armcal import solver

    whole = {f"armcal.solver.{m}" for m in solver.MODULES}
    bad = [f"{module} -> {d}" for module in MODULES
           if not module.startswith("armcal.solver") and not module.startswith("armcal.core")
           for d in _imports_under(module, "armcal.solver")
           if d != "armcal.solver" and d not in whole]
    assert not bad, "imports past the solver's public face:\n" + "\n".join(bad)


def test_the_solvers_public_face_resolves():
    from armcal import solver

    for name, module in solver.SURFACE.items():
        assert module.startswith("armcal.solver."), name
        assert getattr(solver, name) is getattr(__import__(module, fromlist=[name]), name)
    assert sorted(solver.__all__) == sorted([*solver.SURFACE, *solver.MODULES])
