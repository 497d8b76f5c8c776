"""Names in the prose resolve: every dotted ``armcal.<package>.<module>[.<name>]`` name and
every repository path (``capture/store/session.py``, ``tests/...``, ``solver/detection/``)
mentioned in a docstring or comment of a Python file, in ``docs/*.md``, ``README.md`` or a
config's comments names a module, attribute, file or folder that exists, so a module that moves
takes its references with it.

Resolved statically (the source's syntax trees, nothing imported): a dotted name is the longest
module prefix it has, then attributes defined in that module (functions, classes, assignments,
imports) and in the classes found on the way (methods, fields).
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TOP = ("core", "solver", "drivers", "capture", "configs", "tests", "bench", "docs")
SKIP = {".git", "build", "dist", "__pycache__", ".venv", "venv", ".tox", ".pytest_cache"}
DOTTED = re.compile(r"(?<![\w./-])armcal(?:\.[A-Za-z_]\w*)+")
#: The same names without the ``armcal.`` prefix (``capture.store.verify``), not file names.
RELATIVE = re.compile(r"(?<![\w./-])(?:core|solver|drivers|capture)(?:\.[A-Za-z_]\w*)+"
                      r"(?![\w/-])")
FILE_SUFFIXES = ("py", "md", "yaml", "yml", "json", "jsonl", "png", "txt", "csv", "toml")
PATH = re.compile(r"(?<![\w./-])(?:" + "|".join(TOP) + r")/[\w./*-]*")
ROLE = re.compile(r":[a-z]+:`~?$")


def _python_files() -> list[Path]:
    return sorted(p for p in REPO.rglob("*.py")
                  if not any(part in SKIP or part.endswith(".egg-info")
                             for part in p.relative_to(REPO).parts))


def _prose_of_python(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every docstring and comment of a Python file."""
    source = path.read_text(encoding="utf-8")
    out = []
    for node in ast.walk(ast.parse(source)):
        # docstrings, and the strings that document an assignment: string statements
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and \
                isinstance(node.value.value, str):
            out.append((node.lineno, node.value.value))
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            out.append((token.start[0], token.string))
    return out


def _prose() -> list[tuple[str, str]]:
    """(where, text) of every piece of prose checked."""
    out = []
    for path in _python_files():
        rel = path.relative_to(REPO)
        out += [(f"{rel}:{line}", text) for line, text in _prose_of_python(path)]
    for path in [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]:
        if path.is_file():
            for line, text in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                out.append((f"{path.relative_to(REPO)}:{line}", text))
    for path in sorted((REPO / "configs").rglob("*.yaml")):  # the configs' comments
        for line, text in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if "#" in text:
                out.append((f"{path.relative_to(REPO)}:{line}", text.split("#", 1)[1]))
    return out


def _module_file(name: str) -> Path | None:
    """The source of the armcal module ``name`` (``armcal.<package>.<module>``), or None."""
    parts = name.split(".")[1:]
    base = REPO.joinpath(*parts)
    for candidate in (base / "__init__.py", base.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None


def _names_in(body: list[ast.stmt]) -> dict[str, ast.AST | None]:
    """Names a module or class body defines: name -> its class node (else None)."""
    names: dict[str, ast.AST | None] = {}
    for node in body:
        if isinstance(node, ast.ClassDef):
            names[node.name] = node
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            names[node.name] = None
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                for leaf in ast.walk(target):
                    if isinstance(leaf, ast.Name):
                        names[leaf.id] = None
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names[node.target.id] = None
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            for alias in node.names:
                names[(alias.asname or alias.name).split(".")[0]] = None
        elif isinstance(node, (ast.If, ast.Try)):
            for inner in (node.body, getattr(node, "orelse", []),
                          *[h.body for h in getattr(node, "handlers", [])]):
                names.update(_names_in(inner))
    return names


@cache
def _module_names(path: Path) -> dict[str, ast.AST | None]:
    """What a module defines; for a module with a ``__getattr__`` serving a ``SURFACE`` dict
    (the root ``__init__.py``), that dict's names too."""
    body = ast.parse(path.read_text(encoding="utf-8")).body
    names = _names_in(body)
    if "__getattr__" in names:
        for node in body:
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict) and any(
                    isinstance(t, ast.Name) and t.id == "SURFACE" for t in node.targets):
                names.update({k.value: None for k in node.value.keys
                              if isinstance(k, ast.Constant) and isinstance(k.value, str)})
    return names


def resolves(name: str) -> bool:
    """Whether the dotted ``armcal...`` name is a module, or attributes of one."""
    parts = name.split(".")
    for cut in range(len(parts), 0, -1):
        module = ".".join(parts[:cut])
        path = _module_file(module) if cut > 1 else REPO / "__init__.py"
        if path is None or not path.is_file():
            continue
        rest = parts[cut:]
        if not rest:
            return True
        names = _module_names(path)
        for attr in rest:
            if attr not in names:
                if (path.parent / attr).is_dir() or (path.parent / f"{attr}.py").is_file():
                    break  # a submodule: the longer cut decides (it was tried first)
                return False
            node = names[attr]
            names = _names_in(node.body) if isinstance(node, ast.ClassDef) else {}
        else:
            return True
        return False
    return False


def _path_exists(text: str) -> bool:
    """Whether a repository path (or glob: ``configs/sim_cell*.yaml``) names something; a
    placeholder (``tests/...``) is taken as named."""
    text = text.rstrip(".,;:)")
    if "..." in text:
        return True
    if "*" in text:
        return bool(list(REPO.glob(text)))
    return (REPO / text).exists()


def _names_a_module(text: str, match: re.Match) -> bool:
    """Whether an unprefixed dotted name (``capture.store.verify``) is meant as armcal's: in a
    Sphinx role, or starting with a package and a module that exist (``solver.converged``, a
    calibration-file key, is neither)."""
    name = match.group(0)
    if name.rsplit(".", 1)[-1] in FILE_SUFFIXES:
        return False
    if ROLE.search(text[:match.start()]):  # as in :mod:`capture.store.atomic`
        return True
    return _module_file("armcal." + ".".join(name.split(".")[:2])) is not None


@cache
def _references() -> tuple[tuple[str, str, str], ...]:
    """(kind, reference, where) of every reference in the prose."""
    out = []
    for where, text in _prose():
        out += [("name", m.group(0), where) for m in DOTTED.finditer(text)]
        out += [("name", f"armcal.{m.group(0)}", where) for m in RELATIVE.finditer(text)
                if _names_a_module(text, m)]
        out += [("path", m.group(0), where) for m in PATH.finditer(text)]
    return tuple(out)


def test_dotted_names_resolve():
    bad = [f"{where}: {ref}" for kind, ref, where in _references()
           if kind == "name" and not resolves(ref)]
    assert not bad, "stale armcal.* references:\n" + "\n".join(bad)


def test_repository_paths_exist():
    bad = [f"{where}: {ref}" for kind, ref, where in _references()
           if kind == "path" and not _path_exists(ref)]
    assert not bad, "paths that do not exist:\n" + "\n".join(bad)


def test_the_check_sees_references():
    """Guard: it finds references, and tells a stale one from a good one."""
    kinds = {kind for kind, _, _ in _references()}
    assert kinds == {"name", "path"} and len(_references()) > 50
    assert resolves("armcal.capture.store.session.Session.read_image")
    assert resolves("armcal.core.errors.InputError")
    assert resolves("armcal.solver")
    assert not resolves("armcal.capture.store.no_such_module")
    assert not resolves("armcal.capture.store.session.no_such_function")
    assert not resolves("armcal.capture.store.session.Session.no_such_method")
    assert _path_exists("capture/store/session.py") and not _path_exists("capture/nothing.py")


@pytest.mark.parametrize("text,found", [
    ("see :mod:`armcal.capture.store.records`.", ["armcal.capture.store.records"]),
    ("(``~armcal.core.errors.InputError``)", ["armcal.core.errors.InputError"]),
    ("not myarmcal.x nor armcal alone", []),
])
def test_dotted_names_are_found_in_prose(text, found):
    assert [m.group(0) for m in DOTTED.finditer(text)] == found
