"""YAML files armcal reads and writes: board and intrinsics files (docs/design.md), generic YAML.

Every loader names the file (and line, for syntax errors) in its :class:`InputError`.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path

import numpy as np
import yaml

from armcal.capture.store.atomic import write_text_atomic
from armcal.capture.store.limits import (
    DEFAULT_YAML_BYTES,
    YAML_BYTES,
    YAML_MAX_DEPTH,
    YAML_MAX_VALUES,
    YAML_VALUES,
    check_file_size,
    shorten,
)
from armcal.core.errors import InputError
from armcal.solver import BoardSpec, Intrinsics, board_from_dict


def load_yaml(path: Path, what: str = "file") -> object:
    """Parse a YAML file; InputError naming the file (and line) when missing, malformed, larger
    than a ``what`` can be, or expanding (through aliases) to more values than a ``what`` holds
    (:mod:`armcal.capture.store.limits`)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder, expected a {what}")
    if not path.is_file():
        raise InputError(f"{path}: {what} not found")
    check_file_size(path, YAML_BYTES.get(what, DEFAULT_YAML_BYTES), what)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read {what} ({shorten(exc, 120)})") from None
    return parse_yaml(text, str(path), what)


_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def parse_yaml(text: str, where: str, what: str = "file") -> object:
    """Parse YAML ``text`` (from ``where``) safely: the node graph is checked for size, depth
    and recursive aliases before any value is built, so an alias bomb fails at once."""
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_structure(node, where, what)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise InputError(f"{where}{line}: not valid YAML ({shorten(problem, 120)})") from None
    except RecursionError:
        raise InputError(f"{where}: not valid YAML (nested too deeply)") from None
    finally:
        loader.dispose()


def _check_structure(root, where: str, what: str) -> None:
    """InputError when the document under ``root`` expands to too many values, nests too
    deeply or holds a recursive alias. Iterative, with each shared (aliased) node counted once
    per use but visited once."""
    limit = YAML_VALUES.get(what, YAML_MAX_VALUES)
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    on_path: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        children = _children(node)
        if done:
            on_path.discard(key)
            size[key] = 1 + sum(size[id(c)] for c in children)
            depth[key] = 1 + max((depth[id(c)] for c in children), default=0)
            if size[key] > limit:
                raise InputError(f"{where}: the {what} expands to more than {limit} "
                                 "values (through YAML aliases?); refused")
            if depth[key] > YAML_MAX_DEPTH:
                raise InputError(f"{where}: the {what} nests more than {YAML_MAX_DEPTH} levels "
                                 "deep; refused")
            continue
        if key in size:
            continue
        if key in on_path:
            mark = node.start_mark
            raise InputError(f"{where} line {mark.line + 1}: a YAML alias refers to a value that "
                             "contains it (a recursive alias); refused")
        on_path.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in children if id(c) not in size)


def _children(node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def _plain(value):
    """Numpy scalars/arrays and enums (a Setup) to plain Python for YAML."""
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def dump_yaml(data: dict) -> str:
    """YAML text of ``data`` (numpy values converted), keys in insertion order."""
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml's: the same text, 4x faster
    return yaml.dump(_plain(data), Dumper=dumper, sort_keys=False, default_flow_style=None,
                     width=100)


def save_yaml(path: Path, data: dict) -> None:
    """Write ``data`` as YAML atomically."""
    write_text_atomic(Path(path), dump_yaml(data))


def load_board(path: Path) -> BoardSpec:
    """Read a board file (docs/design.md, "Board file")."""
    return board_from_dict(load_yaml(path, "board file"), where=str(path))


def load_intrinsics(path: Path) -> Intrinsics:
    """Read an intrinsics file in the ROS camera_info layout (docs/design.md, "Intrinsics file")."""
    from armcal.solver import intrinsics_from_dict

    data = load_yaml(path, "intrinsics file")
    return intrinsics_from_dict(data, where=str(path))


def save_intrinsics(path: Path, intrinsics: Intrinsics) -> None:
    """Write intrinsics in the ROS camera_info layout (docs/design.md), atomically."""
    from armcal.solver import intrinsics_to_dict

    save_yaml(path, intrinsics_to_dict(intrinsics))


def require_mapping(data, where: str) -> dict:
    """``data`` if it is a mapping, else InputError naming ``where``."""
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a mapping of keys to values, got "
                         f"{type(data).__name__}")
    return data
