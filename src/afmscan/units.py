"""Parsing of quantities with units for the command line (``5um``, ``100nm``, ``1Hz``).

The library itself works in SI units; only the CLI accepts suffixed strings.
"""

from __future__ import annotations

import re

from ._shared.errors import InputError

__all__ = ["parse_quantity", "parse_length", "parse_frequency", "parse_time",
           "parse_shape"]

_UNITS = {
    "length": {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "μm": 1e-6, "micron": 1e-6,
               "nm": 1e-9, "pm": 1e-12, "A": 1e-10, "Å": 1e-10},
    "frequency": {"Hz": 1.0, "kHz": 1e3, "MHz": 1e6},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "μs": 1e-6, "ns": 1e-9, "min": 60.0},
    "voltage": {"V": 1.0, "mV": 1e-3, "uV": 1e-6},
}
_NUM = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s].*?)?\s*$")


def parse_quantity(text, kind):
    """Parse ``text`` such as ``"5um"`` into an SI float of the given kind.

    Parameters
    ----------
    text : str or float
        A number (taken as SI) or a number followed by a unit.
    kind : {"length", "frequency", "time", "voltage"}

    Returns
    -------
    float
        Value in metres, hertz, seconds or volts.

    Raises
    ------
    ValueError
        For an unparsable number or an unknown unit, naming the valid units.
    """
    units = _UNITS[kind]
    if isinstance(text, (int, float)):
        return float(text)
    m = _NUM.match(str(text))
    if not m:
        raise InputError(f"cannot read {text!r} as a {kind}; write e.g. "
                         f"'5{next(iter(units))}' (units: {', '.join(units)})")
    value, unit = float(m.group(1)), (m.group(2) or "")
    if not unit:
        return value
    if unit not in units:
        raise InputError(f"unknown {kind} unit {unit!r} in {text!r}; use one of {', '.join(units)}")
    return value * units[unit]


def parse_length(text):
    """Length in metres from ``"5um"``, ``"100nm"``, ``"5e-6"`` ..."""
    return parse_quantity(text, "length")


def parse_frequency(text):
    """Frequency in hertz from ``"1Hz"``, ``"2kHz"`` ..."""
    return parse_quantity(text, "frequency")


def parse_time(text):
    """Time in seconds from ``"3ms"``, ``"40us"`` ..."""
    return parse_quantity(text, "time")


def parse_shape(text):
    """Pixel grid ``"512x512"`` (rows x cols) or ``"512"`` (square) as ``(rows, cols)``."""
    parts = str(text).lower().replace("×", "x").split("x")
    try:
        dims = tuple(int(p) for p in parts)
    except ValueError:
        dims = ()
    if len(dims) == 1:
        dims = dims * 2
    if len(dims) != 2 or min(dims) < 1:
        raise InputError(f"cannot read {text!r} as an image shape; write ROWSxCOLS, e.g. 512x512")
    return dims
