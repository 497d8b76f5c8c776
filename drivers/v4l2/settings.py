"""Settings of a V4L2 camera (:class:`V4L2Settings`), validated once, read from a config mapping.

Units are the driver's own, as V4L2 reports them through OpenCV (no range normalisation): for
UVC cameras ``exposure`` is ``exposure_time_absolute`` in 100 µs steps, ``gain`` and ``focus``
are unitless driver steps, ``white_balance_temperature`` is in kelvin. Sizes are pixels, rates
frames per second, times seconds.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field, field_validator, model_validator

from armcal.core.config import BadValue, ConfigModel, Expect, Problem, is_number, parse

#: Every property the adapter sets and reads back, in the order it applies them.
PROPERTY_NAMES = (
    "fourcc", "width", "height", "fps", "buffer_count",
    "auto_exposure", "autofocus", "auto_white_balance",
    "exposure", "gain", "focus", "white_balance_temperature",
)
#: Properties whose read-back mismatch is an error unless configured otherwise.
DEFAULT_STRICT = ("fourcc", "width", "height")
#: OpenCV's V4L2 backend accepts 1..10 buffers (CAP_PROP_BUFFERSIZE).
MAX_BUFFERS = 10
#: (manual value, the auto mode it needs off) pairs: a manual value needs its auto mode False.
_NEEDS_AUTO_OFF = {"exposure": "auto_exposure", "focus": "autofocus",
                   "white_balance_temperature": "auto_white_balance"}

_DEVICE_WORDS = "a device path such as /dev/video0 or an index >= 0"
_FOURCC_WORDS = "four ASCII characters such as 'YUYV' or 'MJPG'"


def _device(value: Any) -> Any:
    if isinstance(value, str) and value.strip():
        return value
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return value
    raise BadValue(_DEVICE_WORDS)


def _fourcc(value: Any) -> Any:
    if isinstance(value, str) and len(value) == 4 and value.isascii() and value.isprintable():
        return value
    raise BadValue(_FOURCC_WORDS)


def _driver_units(value: Any) -> Any:
    """A finite number kept as given (an int stays an int, as the messages show it), or None."""
    if value is None or is_number(value):
        return value
    raise BadValue("a finite number in driver units, or null")


def _listed(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


_Positive = Annotated[float, Field(gt=0)]
_PositiveInt = Annotated[int, Field(gt=0), Expect("a positive integer (pixels)")]
_DriverUnits = Annotated[int | float | None, BeforeValidator(_driver_units)]


class V4L2Settings(ConfigModel):
    """What to ask of a V4L2 camera; ``None`` for a control means "leave it as the device has it".

    Attributes:
        device: device node path (``"/dev/video0"``) or index (``0`` for ``/dev/video0``).
        fourcc: pixel format, four characters (``"YUYV"``, ``"MJPG"``, ``"GREY"``).
        width, height: frame size, pixels. The driver picks the nearest size it has.
        fps: frame rate, frames per second.
        buffer_count: V4L2 capture buffers, 1..10 (the driver may round up). Also the number
            of stale frames a flush may have to discard.
        auto_exposure: False = manual (V4L2 menu value 1), True = aperture priority (3).
        exposure: manual exposure in driver units (UVC: 100 µs); needs ``auto_exposure`` False.
        gain: sensor gain, driver units.
        autofocus: False = fixed focus, True = continuous autofocus.
        focus: manual focus position, driver units; needs ``autofocus`` False.
        auto_white_balance: False = fixed white balance, True = automatic.
        white_balance_temperature: kelvin; needs ``auto_white_balance`` False.
        grab_timeout_s: seconds :meth:`V4L2Camera.open` waits for the first frame.
        readback_tolerance: a numeric read-back matches when
            ``abs(got - asked) <= readback_tolerance * max(1, abs(asked))``.
        strict: property names (from :data:`PROPERTY_NAMES`) whose mismatch raises
            :class:`~core.errors.DeviceError` instead of adding a warning.
    """

    device: Annotated[str | int, BeforeValidator(_device), Expect(_DEVICE_WORDS)] = Field(
        description="a path such as /dev/video0, or an index")
    fourcc: Annotated[str, BeforeValidator(_fourcc), Expect(_FOURCC_WORDS)] = "YUYV"
    width: _PositiveInt = 1280
    height: _PositiveInt = 720
    fps: Annotated[float, Field(gt=0), Expect("a positive number (frames per second)")] = 30.0
    buffer_count: Annotated[int, Field(ge=1, le=MAX_BUFFERS)] = 4
    auto_exposure: bool | None = False
    exposure: _DriverUnits = None
    gain: _DriverUnits = None
    autofocus: bool | None = False
    focus: _DriverUnits = None
    auto_white_balance: bool | None = False
    white_balance_temperature: _DriverUnits = None
    grab_timeout_s: Annotated[_Positive, Expect("a positive number of seconds")] = 2.0
    readback_tolerance: Annotated[float, Field(ge=0),
                                  Expect("a number >= 0 (fraction of the asked value)")] = 0.01
    strict: Annotated[tuple[Literal[PROPERTY_NAMES], ...], BeforeValidator(_listed),
                      Expect("a list of property names")] = DEFAULT_STRICT

    @field_validator("strict", mode="before")
    @classmethod
    def _names_known(cls, value: Any) -> Any:
        for name in value if isinstance(value, (list, tuple)) else ():
            if name not in PROPERTY_NAMES:
                raise Problem(f"names unknown property {name!r} (expected some of: "
                              f"{', '.join(PROPERTY_NAMES)})")
        return value

    @model_validator(mode="after")
    def _manual_needs_auto_off(self) -> V4L2Settings:
        for manual, auto in _NEEDS_AUTO_OFF.items():
            if getattr(self, manual) is not None and getattr(self, auto) is not False:
                raise Problem(f"is a manual value: it needs {auto!r} false, got "
                              f"{getattr(self, auto)!r}", key=manual)
        return self

    @property
    def device_path(self) -> str:
        """The device node, for messages: the path, or ``/dev/video<index>``."""
        return self.device if isinstance(self.device, str) else f"/dev/video{self.device}"

    @classmethod
    def from_dict(cls, mapping: Mapping[str, Any], where: str) -> V4L2Settings:
        """Settings from a config mapping (e.g. a YAML ``camera.v4l2:`` section).

        ``where`` names the source in error messages (``"configs/ur_cell_example.yaml: camera"``).
        Raises InputError naming ``where`` and the offending key: unknown or missing keys,
        wrong types, values out of range, a manual value whose auto mode is not off.
        """
        return parse(cls, dict(mapping) if isinstance(mapping, Mapping) else mapping, where)
