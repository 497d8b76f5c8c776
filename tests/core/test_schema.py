"""The one file-section mechanism: a dataclass written by its own fields, read back checked."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
import pytest

from armcal.core.errors import InputError
from armcal.core.schema import decode, encode, stored


class Colour(enum.Enum):
    RED = "red"
    BLUE = "blue"


@dataclass(frozen=True)
class Axis:
    std_mm: np.ndarray = stored(decimals=2, shape=(3,))
    axes: str = stored()


@dataclass(frozen=True)
class Shift:
    moved_mm: float = stored(decimals=1)


@dataclass(frozen=True)
class Section:
    transforms: dict[str, Axis] = stored(inline=r"T_[a-z]+_[a-z]+")
    rms_px: float = stored(decimals=3)
    count: int = stored()
    kind: Literal["a", "b"] = stored()
    colour: Colour = stored()
    names: tuple[str, ...] = stored(default=())
    per_frame_px: dict[str, float] = stored(decimals=1, default_factory=dict)
    shift: Shift | None = stored(flatten=True, default=None)
    note: str | None = stored(omit_none=True, default=None)
    cache: np.ndarray | None = stored(transient=True, default=None, compare=False)
    condition: float | None = stored(significant=3, default=None)
    file_derived: ClassVar[tuple[str, ...]] = ("double_rms_px",)

    @property
    def double_rms_px(self) -> float:
        return 2 * self.rms_px

    @staticmethod
    def file_upgrade(data: dict) -> dict:
        if "count" not in data and "n" in data:  # an older name
            data["count"] = data.pop("n")
        return data


def _section(**kw) -> Section:
    values = dict(transforms={"T_base_camera": Axis(np.array([1.234, 2.0, 3.0]), "base frame")},
                  rms_px=0.12345, count=3, kind="a", colour=Colour.BLUE, names=("f1", "f2"),
                  per_frame_px={"f1": 0.26}, shift=Shift(1.26), cache=np.ones(2),
                  condition=123456.0)
    values.update(kw)
    return Section(**values)


def test_written_by_its_fields_rounded_as_declared():
    data = encode(_section())
    assert data == {"T_base_camera": {"std_mm": [1.23, 2.0, 3.0], "axes": "base frame"},
                    "rms_px": 0.123, "count": 3, "kind": "a", "colour": "blue",
                    "names": ["f1", "f2"], "per_frame_px": {"f1": 0.3}, "moved_mm": 1.3,
                    "condition": 123000.0, "double_rms_px": 0.246}  # from the rms as written


def test_read_back_is_the_written_record():
    data = encode(_section())
    back = decode(Section, data, "x.yaml")
    assert encode(back) == data
    assert back.cache is None and back.shift == Shift(1.3)
    assert back.names == ("f1", "f2") and back.colour is Colour.BLUE
    np.testing.assert_array_equal(back.transforms["T_base_camera"].std_mm, [1.23, 2.0, 3.0])


def test_optional_flattened_section_absent_reads_as_none_and_upgrade_applies():
    data = encode(_section(shift=None))
    assert "moved_mm" not in data and "note" not in data
    data["n"] = data.pop("count")
    back = decode(Section, data, "x.yaml")
    assert back.shift is None and back.count == 3


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.__setitem__("rms_px", "0.5"), r"x.yaml: 'sec.rms_px' must be a finite number, "
                                                r"got '0.5'"),
    (lambda d: d.__setitem__("count", True), r"'sec.count' must be an integer, got True"),
    (lambda d: d.__setitem__("kind", "c"), r"'sec.kind' must be one of a, b, got 'c'"),
    (lambda d: d.__setitem__("colour", "green"), r"'sec.colour' must be one of red, blue"),
    (lambda d: d.__setitem__("names", "f1"), r"'sec.names' must be a list, got 'f1'"),
    (lambda d: d["names"].__setitem__(1, 7), r"'sec.names\[1\]' must be a string, got 7"),
    (lambda d: d["T_base_camera"].__setitem__("std_mm", [1, 2]),
     r"'sec.T_base_camera.std_mm' must be finite numbers of shape \(3,\)"),
    (lambda d: d["per_frame_px"].__setitem__("f1", float("nan")),
     r"'sec.per_frame_px.f1' must be a finite number"),
    (lambda d: d.pop("rms_px"), r"missing key 'sec.rms_px'"),
    (lambda d: d.__setitem__("moved_mm", None), r"'sec.moved_mm' must be a finite number"),
])
def test_every_bad_value_is_named_by_its_key(edit, message):
    data = encode(_section())
    edit(data)
    with pytest.raises(InputError, match=message):
        decode(Section, data, "x.yaml", "sec")


def test_unknown_keys_are_ignored_and_a_non_mapping_refused():
    data = {**encode(_section()), "added_by_a_newer_armcal": 1}
    assert decode(Section, data, "x.yaml").count == 3
    with pytest.raises(InputError, match=r"'sec' must be a mapping, got \[1\]"):
        decode(Section, [1], "x.yaml", "sec")


def test_a_transient_field_needs_a_default():
    with pytest.raises(TypeError, match="transient"):
        stored(transient=True)
