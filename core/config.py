"""Typed, frozen configuration objects (pydantic 2), parsed once, with one-line errors.

Every config section is a :class:`ConfigModel`: frozen, unknown keys refused, strict types
(``"7"`` is not an integer, ``true`` is not a number), no NaN or infinity. :func:`parse`
validates a mapping (read from YAML) into one and turns every failure into ONE
:class:`~armcal.core.errors.InputError` line naming the source, the dotted key, what was expected
and the value (shortened)::

    cell.yaml: unknown key 'validation.rms_mmm' (did you mean 'rms_mm'? known: p95_mm, ...)
    cell.yaml: 'plan.n_poses' must be an integer >= 3, got 'many'
    cell.yaml: missing key 'robot.ur.host' (the controller's address)

Validators say what is wrong by raising :class:`BadValue`, :class:`Problem` or :class:`Missing`
(ValueErrors that pydantic collects with their location). An :class:`InputError` raised inside a
validator (a loader with messages of its own, e.g. the board file's) passes through unchanged.
Validators find the source name in ``info.context["where"]`` (set by :func:`parse`).

This module imports nothing of armcal but the errors (and nothing but pydantic besides).
"""

from __future__ import annotations

import difflib
import math
import numbers
import types
import typing
from typing import Annotated, Any, ClassVar, Literal, get_args, get_origin

from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationError, ValidationInfo

from armcal.core.errors import InputError, short_repr

_UNSET = object()


class BadValue(ValueError):
    """A value is not what ``expected`` says (``"a list of 3 numbers"``).

    ``key`` (dotted, relative to where the validator runs) and ``value`` point at a part of
    the value when the validator checks inside it."""

    def __init__(self, expected: str, key: str | None = None, value: Any = _UNSET):
        super().__init__(expected)
        self.expected, self.key, self.value = expected, key, value


class Problem(ValueError):
    """Something else is wrong; ``message`` reads after the key (``"is set from 'robot.limits':
    give it there only"``), or alone when there is no key."""

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


class Missing(ValueError):
    """A key is required here (``why`` says what it is for)."""

    def __init__(self, why: str = "", key: str | None = None):
        super().__init__(why)
        self.why, self.key = why, key


class Expect:
    """Annotation marker: what a field expects, in words, for messages (``Annotated[..,
    Expect("four ASCII characters")]``); without it the words come from the type."""

    def __init__(self, words: str):
        self.words = words


class ConfigModel(BaseModel):
    """Base of every config section: frozen, extra keys forbidden, strict types, finite numbers.

    Constructing one directly (``MotionLimits(...)``) validates too and raises InputError
    naming the class; :func:`parse` is the way to read a mapping from a file.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True,
                              strict=True, allow_inf_nan=False)
    #: field name -> the keys its section accepts in a file, where they differ from the fields of
    #: the section's model (some of its values are filled in from elsewhere in the file).
    section_keys: ClassVar[dict[str, tuple[str, ...]]] = {}

    def __init__(self, /, **data: Any):
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise InputError(describe(exc, type(self), type(self).__name__)) from None

    # pydantic calls a custom __init__ during validation (dropping the validation context);
    # this marker says it is the base one in behaviour, so model_validate does not call it.
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]


def parse(model_cls: type[ConfigModel], data: Any, where: str,
          context: dict | None = None) -> Any:
    """``data`` validated into ``model_cls``; InputError (one line, starting with ``where``)
    when it is not valid. ``context`` is handed to the validators (with ``where`` added)."""
    try:
        return model_cls.model_validate(data, context={"where": where, **(context or {})})
    except ValidationError as exc:
        raise InputError(describe(exc, model_cls, where)) from None


def where_of(info: ValidationInfo, default: str = "config") -> str:
    """The source name a validator should put in messages."""
    return (info.context or {}).get("where", default)


def fill_in(section: dict, values: dict, homes: dict[str, str]) -> dict:
    """``section`` (a raw mapping) with ``values`` added: settings a file gives elsewhere.
    Problem at a key of ``values`` the section sets itself, naming its home (``homes[key]``)."""
    for key in values:
        if key in section:
            raise Problem(f"is set from '{homes[key]}': give it there only", key=key)
    return {**section, **values}


def vector(n: int, words: str | None = None):
    """Annotated type: ``n`` finite numbers (a list, tuple or numpy array) as a tuple of
    floats."""
    words = words or f"a list of {n} numbers"

    def check(value):
        if hasattr(value, "tolist") and not isinstance(value, (list, tuple)):
            value = value.tolist()  # a numpy array
        if not (isinstance(value, (list, tuple)) and len(value) == n
                and all(is_number(v) for v in value)):
            raise BadValue(words)
        return tuple(float(v) for v in value)

    return Annotated[tuple[float, ...], BeforeValidator(check), Expect(words)]


def is_number(value: Any) -> bool:
    """A finite real number that is not a bool."""
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and math.isfinite(float(value)))


# ---- messages --------------------------------------------------------------------------------
def describe(exc: ValidationError, model_cls: type[BaseModel], where: str) -> str:
    """One line for a ValidationError of ``model_cls``: its first error, and how many more."""
    errors = exc.errors(include_url=False)
    text = _error_text(errors[0], model_cls)
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{where}: {text}{more}"


def _error_text(error: dict, model_cls: type[BaseModel]) -> str:
    loc = tuple(error["loc"])
    cause = (error.get("ctx") or {}).get("error")
    if isinstance(cause, (BadValue, Problem, Missing)) and cause.key:
        loc += tuple(cause.key.split("."))
    path = _dotted(loc)
    kind = error["type"]
    if kind == "extra_forbidden":
        return f"unknown key '{path}'{_hint(str(loc[-1]), _known_keys(model_cls, loc[:-1]))}"
    if kind == "missing" or isinstance(cause, Missing):
        why = cause.why if isinstance(cause, Missing) else _description(model_cls, loc)
        return f"missing key '{path}'" + (f" ({why})" if why else "")
    if isinstance(cause, Problem) or (cause is not None and not isinstance(cause, BadValue)):
        text = str(cause)
        if not path:
            return text
        return f"'{path}' {text}" if isinstance(cause, Problem) else f"'{path}': {text}"
    value = error.get("input")
    if isinstance(cause, BadValue):
        expected = cause.expected
        if cause.value is not _UNSET:
            value = cause.value
    else:
        expected = _expected(model_cls, loc) or _from_message(error["msg"])
    subject = f"'{path}' must be" if path else "expected"
    return f"{subject} {expected}, got {short_repr(value)}"


def _dotted(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _hint(name: str, known: list[str] | None) -> str:
    if not known:
        return ""
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.65)
    listed = ", ".join(known)
    return f" (did you mean '{close[0]}'? known: {listed})" if close else f" (known: {listed})"


def _from_message(msg: str) -> str:
    return msg.removeprefix("Input should be ").removeprefix("Value error, ")


# ---- walking the models along an error's location --------------------------------------------
def _unwrap(tp: Any, metadata: list) -> tuple[Any, list, bool]:
    """(bare type, Annotated metadata, whether None is allowed) of an annotation."""
    nullable = False
    while True:
        if get_origin(tp) is Annotated:
            for item in tp.__metadata__:  # a nested Field(...) holds its constraints inside
                metadata = [*metadata, *getattr(item, "metadata", ()), item]
            tp = get_args(tp)[0]
        elif get_origin(tp) in (typing.Union, types.UnionType):
            args = [a for a in get_args(tp) if a is not type(None)]
            nullable = nullable or len(args) < len(get_args(tp))
            if len(args) != 1:
                return tp, metadata, nullable
            tp = args[0]
        else:
            return tp, metadata, nullable


def _model_of(tp: Any) -> type[BaseModel] | None:
    tp = _unwrap(tp, [])[0]
    return tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None


def _walk(model_cls: type[BaseModel], loc: tuple):
    """(annotation, metadata, description, section-key override) at ``loc``, or None."""
    tp, metadata, description, keys = model_cls, [], None, None
    for part in loc:
        if isinstance(part, int):
            bare, _, _ = _unwrap(tp, metadata)
            args = [a for a in get_args(bare) if a is not Ellipsis]
            if not args:
                return None
            tp = args[part] if len(args) > 1 and part < len(args) else args[0]
            metadata, description, keys = [], None, None
            continue
        model = _model_of(tp)
        field = None if model is None else model.model_fields.get(part)
        if field is None:
            return None
        keys = model.section_keys.get(part)
        tp, metadata, description = field.annotation, list(field.metadata), field.description
    return tp, metadata, description, keys


def _known_keys(model_cls: type[BaseModel], loc: tuple) -> list[str] | None:
    found = _walk(model_cls, loc)
    if found is None:
        return None
    tp, _, _, keys = found
    if keys is not None:
        return sorted(keys)
    model = _model_of(tp)
    return None if model is None else sorted(f.alias or name
                                             for name, f in model.model_fields.items())


def _description(model_cls: type[BaseModel], loc: tuple) -> str | None:
    found = _walk(model_cls, loc)
    return None if found is None else found[2]


def _expected(model_cls: type[BaseModel], loc: tuple) -> str | None:
    """What the field at ``loc`` expects, in words (from its type and constraints)."""
    found = _walk(model_cls, loc)
    if found is None:
        return None
    tp, metadata, nullable = _unwrap(found[0], found[1])
    words = next((m.words for m in metadata if isinstance(m, Expect)), None)
    if words is None:
        words = _type_words(tp, metadata)
    if words is None:
        return None
    return f"{words}, or null" if nullable else words


def _type_words(tp: Any, metadata: list) -> str | None:
    if get_origin(tp) is Literal:
        return "one of " + ", ".join(str(a) for a in get_args(tp))
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a non-empty string" if any(getattr(m, "min_length", 0) for m in metadata) \
            else "a string"
    if tp in (int, float):
        return _bounded("an integer" if tp is int else "a number", metadata)
    if tp is dict or _model_of(tp) is not None:
        return "a mapping"
    if get_origin(tp) in (list, tuple):
        return "a list"
    return None


def _bounded(noun: str, metadata: list) -> str:
    bounds = []
    for name, sign in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        for m in metadata:
            if getattr(m, name, None) is not None:
                bounds.append((name, sign, getattr(m, name)))
    if [(n, v) for n, _, v in bounds] == [("gt", 0)]:
        return noun.replace("a number", "a positive number").replace(
            "an integer", "a positive integer")
    return " and ".join([noun + (f" {bounds[0][1]} {bounds[0][2]:g}" if bounds else ""),
                         *(f"{s} {v:g}" for _, s, v in bounds[1:])])
