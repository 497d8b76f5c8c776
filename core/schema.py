"""One schema for what armcal writes: a dataclass IS its file section.

A section of a file (the calibration file's ``residuals``, ``uncertainty``, ``frames``, ...) is
the dataclass the solver or a workflow returns, written and read by :func:`encode` and
:func:`decode` from the class's own fields and type annotations. The field's name is the file's
key (units in the name: ``rms_px``, ``translation_std_mm``); how a value is written is a
property of its field, declared with :func:`stored`::

    @dataclass(frozen=True)
    class Residuals:
        rms_px: float = stored(decimals=5)
        per_frame_rms_px: dict[str, float] = stored(decimals=4, default_factory=dict)
        covariance: np.ndarray | None = stored(transient=True, default=None)

- ``decimals`` / ``significant``: rounding on writing (floats, arrays, and the numbers inside
  tuples and dicts of the field);
- ``shape``: an array field's shape, checked on reading (finite numbers only);
- ``omit_none``: the key is left out when the value is None;
- ``transient``: not in the file (a default is then required: what a read-back record holds);
- ``inline``: a ``dict[str, Section]`` whose items are keys of the section itself (the
  calibration file's ``uncertainty.T_base_camera``), recognised on reading by a regular
  expression over the key;
- ``flatten``: a nested section whose keys are written into this one (an optional one reads as
  None when none of its keys is there).

A class may also name ``file_derived`` (a ClassVar tuple of property names: written after the
fields, computed from the values as written, for a reader's convenience, and ignored on
reading) and ``file_upgrade`` (a staticmethod
mapping an older file's section to the current layout before it is read). Keys a section does
not declare are ignored on reading (a newer armcal's additions).

Every value is checked on reading against the field's type (bool, int, float, str, enums,
``Literal``, numpy arrays, tuples, lists, dicts, nested sections, ``X | None``); anything else is
one :class:`~armcal.core.errors.InputError` naming the file and the dotted key, what was
expected and the value: ``cal.yaml: 'residuals.rms_px' must be a finite number, got None``.

Why not pydantic (already a dependency, used for the config files): in strict mode it refuses
a YAML list for a tuple field and numpy arrays need custom schemas; in lax mode it turns
``"0.5"`` into a number. The rules above are the whole mechanism, typed by the same annotations.

This module imports nothing of armcal but the errors.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import re
import sys
import types
import typing
from dataclasses import MISSING, dataclass
from typing import Any, Literal, get_args, get_origin

import numpy as np

from armcal.core.errors import InputError, short_repr

_META = "armcal.schema"


@dataclass(frozen=True)
class Spec:
    """How one field is written and read (see the module docstring)."""

    decimals: int | None = None
    significant: int | None = None
    shape: tuple[int, ...] | None = None
    omit_none: bool = False
    transient: bool = False
    inline: str | None = None
    flatten: bool = False


def stored(*, decimals: int | None = None, significant: int | None = None,
           shape: tuple[int, ...] | None = None, omit_none: bool = False,
           transient: bool = False, inline: str | None = None, flatten: bool = False,
           default: Any = MISSING,
           default_factory: Any = MISSING, compare: bool = True, repr: bool = True) -> Any:
    """A dataclass field with its file properties (``dataclasses.field`` otherwise)."""
    if transient and default is MISSING and default_factory is MISSING:
        raise TypeError("a transient field needs a default (what a record read back holds)")
    spec = Spec(decimals, significant, shape, omit_none, transient, inline, flatten)
    return dataclasses.field(default=default, default_factory=default_factory,
                             compare=compare, repr=repr, metadata={_META: spec})


def spec_of(field: dataclasses.Field) -> Spec:
    return field.metadata.get(_META) or Spec()


# ---- writing -----------------------------------------------------------------------------------
def encode(obj: Any, spec: Spec = Spec()) -> Any:
    """``obj`` as plain YAML/JSON values: sections as mappings (keys in field order, then the
    derived ones), arrays and tuples as lists, enums as their values, numbers rounded as their
    field says."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _round(float(obj), spec)
    if isinstance(obj, np.ndarray):
        return encode(obj.tolist(), spec)
    if isinstance(obj, (list, tuple)):
        return [encode(v, spec) for v in obj]
    if isinstance(obj, dict):
        return {str(k): encode(v, spec) for k, v in obj.items()}
    if dataclasses.is_dataclass(obj):
        return _encode_section(obj)
    raise TypeError(f"cannot write a {type(obj).__name__} into a file section")


def _round(x: float, spec: Spec) -> float:
    if not math.isfinite(x):
        return x
    if spec.decimals is not None:
        return round(x, spec.decimals)
    if spec.significant is not None:
        return float(f"{x:.{spec.significant}g}")
    return x


def _encode_section(obj: Any) -> dict:
    out: dict = {}
    for f in dataclasses.fields(obj):
        spec = spec_of(f)
        value = getattr(obj, f.name)
        if spec.transient or (value is None and spec.omit_none):
            continue
        if spec.inline is not None or (spec.flatten and value is not None):
            out.update(encode(value, spec))
        elif not spec.flatten:
            out[f.name] = encode(value, spec)
    derived = getattr(type(obj), "file_derived", ())
    if derived:  # from the values as written, so that a record read back writes the same
        as_written = decode(type(obj), dict(out), "(in memory)")
        for name in derived:
            out[name] = encode(getattr(as_written, name))
    return out


# ---- reading -----------------------------------------------------------------------------------
def decode(tp: Any, data: Any, where: str, key: str = "") -> Any:
    """``data`` read as type ``tp`` (a section class, or any annotation the module supports);
    InputError naming ``where`` and the dotted ``key`` on anything that does not fit."""
    return _decode(tp, data, _Path(where, key), Spec())


@dataclass(frozen=True)
class _Path:
    where: str
    key: str

    def child(self, name: str | int) -> _Path:
        if isinstance(name, int):
            return _Path(self.where, f"{self.key}[{name}]")
        return _Path(self.where, f"{self.key}.{name}" if self.key else str(name))

    def bad(self, expected: str, value: Any) -> InputError:
        subject = f"'{self.key}' must be" if self.key else "expected"
        return InputError(f"{self.where}: {subject} {expected}, got {short_repr(value)}")


def _decode(tp: Any, value: Any, at: _Path, spec: Spec) -> Any:
    tp, nullable = _strip_optional(tp)
    if value is None:
        if nullable or tp is Any:
            return None
        raise at.bad(_words(tp, spec), value)
    if tp is Any or tp is object:
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise at.bad("true or false", value)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise at.bad("an integer", value)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise at.bad("a finite number", value)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise at.bad("a string", value)
        return value
    if tp is np.ndarray:
        return _decode_array(value, at, spec)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            raise at.bad(_words(tp, spec), value) from None
    origin, args = get_origin(tp), get_args(tp)
    if origin is Literal:
        if value not in args:
            raise at.bad(_words(tp, spec), value)
        return value
    if origin in (tuple, list) or tp in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise at.bad("a list", value)
        item = args[0] if args else Any
        items = [_decode(item, v, at.child(i), spec) for i, v in enumerate(value)]
        return tuple(items) if (origin or tp) is tuple else items
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise at.bad("a mapping", value)
        item = args[1] if len(args) == 2 else Any
        return {str(k): _decode(item, v, at.child(str(k)), spec) for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        return _decode_section(tp, value, at)
    raise TypeError(f"cannot read a file section as {tp!r}")


def _decode_array(value: Any, at: _Path, spec: Spec) -> np.ndarray:
    shape = spec.shape
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise at.bad("an array of numbers" + (f" of shape {shape}" if shape else ""),
                     value) from None
    if (shape is not None and a.shape != shape) or not np.all(np.isfinite(a)):
        raise at.bad("finite numbers" + (f" of shape {shape}" if shape else ""), value)
    return a


def _decode_section(cls: type, value: Any, at: _Path) -> Any:
    if not isinstance(value, dict):
        raise at.bad("a mapping", value)
    upgrade = getattr(cls, "file_upgrade", None)
    if upgrade is not None:
        value = upgrade(dict(value))
    fields = [f for f in dataclasses.fields(cls) if f.init]
    declared = {f.name for f in fields}
    hints = _hints(cls)
    kwargs = {}
    for f in fields:
        spec = spec_of(f)
        if spec.transient:
            continue
        if spec.inline is not None:
            pattern = re.compile(spec.inline)
            items = {k: v for k, v in value.items()
                     if k not in declared and isinstance(k, str) and pattern.fullmatch(k)}
            kwargs[f.name] = _decode(hints[f.name], items, at, spec)
        elif spec.flatten:
            kwargs[f.name] = _decode_flat(hints[f.name], value, at)
        elif f.name in value:
            kwargs[f.name] = _decode(hints[f.name], value[f.name], at.child(f.name), spec)
        elif f.default is MISSING and f.default_factory is MISSING:
            raise InputError(f"{at.where}: missing key '{at.child(f.name).key}'")
    try:
        return cls(**kwargs)
    except InputError as exc:  # the class's own checks (SolveOptions' __post_init__)
        raise InputError(f"{at.where}: '{at.key or '.'}': {exc}") from None


def _decode_flat(tp: Any, value: dict, at: _Path) -> Any:
    """A flattened section read from its parent's mapping (None, when optional and absent)."""
    cls, nullable = _strip_optional(tp)
    if nullable and not any(f.name in value for f in dataclasses.fields(cls)):
        return None
    return _decode_section(cls, value, at)


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """Each stored field's annotation, evaluated in the class's module (fields only used in
    memory may name types the module imports for type checking only)."""
    if cls not in _HINTS:
        module = vars(sys.modules[cls.__module__])
        _HINTS[cls] = {f.name: (eval(f.type, module) if isinstance(f.type, str) else f.type)
                       for f in dataclasses.fields(cls) if not spec_of(f).transient}
    return _HINTS[cls]


def _strip_optional(tp: Any) -> tuple[Any, bool]:
    if get_origin(tp) is typing.Annotated:
        tp = get_args(tp)[0]
    if get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0], len(args) < len(get_args(tp))
    return tp, False


def _words(tp: Any, spec: Spec) -> str:
    """What a value of ``tp`` is, in words, for a message."""
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return "one of " + ", ".join(str(m.value) for m in tp)
    if get_origin(tp) is Literal:
        return "one of " + ", ".join(str(a) for a in get_args(tp))
    simple = {bool: "true or false", int: "an integer", float: "a finite number",
              str: "a string", dict: "a mapping", list: "a list", tuple: "a list"}
    if tp in simple:
        return simple[tp]
    if tp is np.ndarray:
        return "finite numbers" + (f" of shape {spec.shape}" if spec.shape else "")
    if get_origin(tp) in (list, tuple):
        return "a list"
    return "a mapping"
