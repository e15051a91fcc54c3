"""Argument checks shared by every package (after python-control's ``mateqn._check_shape``).

Each check returns the value in canonical form or raises :class:`~afmscan._shared.errors.InputError`
with one line that names the argument (or option, or file) and the accepted range.
"""

from __future__ import annotations

import math
import numbers

from .errors import InputError

__all__ = ["MAX_PIXELS", "MIN_SIDE", "check_shape", "check_fraction", "check_positive", "check_int", "check_choice"]

#: Largest image grid, in pixels (4096 x 4096 = 16.8 Mpx, 128 MiB as float64): readers check the
#: size a file's header gives before they allocate the data, planners before they plan.
MAX_PIXELS = 4096 * 4096
#: Smallest number of rows and of columns of an image grid (1 x N line scans are not images).
MIN_SIDE = 2


def check_shape(shape, name="shape", *, min_side=MIN_SIDE, max_pixels=MAX_PIXELS):
    """An image grid ``(rows, cols)`` of integers within ``[min_side, .]`` and ``max_pixels``.

    Parameters
    ----------
    shape : sequence of two ints
    name : str
        What the grid is, for the message (an option such as ``"--shape"``, or a file name).
    min_side : int
        Fewest rows and columns.
    max_pixels : int or None
        Most pixels in all (None: no limit).

    Returns
    -------
    tuple of int
        ``(rows, cols)``.

    Raises
    ------
    InputError
    """
    try:
        rows, cols = shape
        r, c = int(rows), int(cols)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{name}: expected two pixel counts (rows, columns), got {shape!r}") from None
    if (r, c) != (rows, cols) or isinstance(rows, bool) or isinstance(cols, bool):
        raise InputError(f"{name}: pixel counts must be whole numbers, got {rows!r} x {cols!r}")
    if r < min_side or c < min_side:
        raise InputError(f"{name} is {r} x {c} pixels (rows x columns): an image needs at least "
                         f"{min_side} rows and {min_side} columns")
    if max_pixels is not None and r * c > max_pixels:
        side = int(math.isqrt(max_pixels))
        mpx = r * c / 1e6 if r * c < 1e300 else float("inf")     # a hostile header's count may not fit a float
        raise InputError(f"{name} is {r} x {c} pixels ({mpx:.1f} Mpx), above the limit of "
                         f"{max_pixels / 1e6:.1f} Mpx ({side} x {side}); crop or downsample it first")
    return r, c


def check_choice(name, value, choices):
    """``value`` if it is one of ``choices`` (any iterable of names, e.g. a table's keys), else one line
    "unknown <name> <value>; use one of <choices>".

    Examples
    --------
    >>> check_choice("backend", "numpy", ("numba", "numpy"))
    'numpy'
    >>> check_choice("backend", "cuda", ("numba", "numpy"))
    Traceback (most recent call last):
    ...
    afmscan._shared.errors.InputError: unknown backend 'cuda'; use one of numba, numpy
    """
    choices = tuple(choices)
    try:
        if value in choices:
            return value
    except TypeError:                     # an unhashable or incomparable value is not a choice
        pass
    raise InputError(f"unknown {name} {value!r}; use one of {', '.join(map(str, choices))}")


def check_fraction(fraction, name="fraction"):
    """A sampling fraction in ``(0, 1]``."""
    f = _number(fraction, name)
    if not 0.0 < f <= 1.0:
        raise InputError(f"{name} must be in (0, 1], got {fraction!r}")
    return f


def check_positive(value, name, unit="", *, maximum=None, allow_zero=False):
    """A finite number ``> 0`` (``>= 0`` with ``allow_zero``), at most ``maximum`` if given.

    ``unit`` is the SI unit for the message (e.g. ``"m"``, ``"Hz"``).
    """
    v = _number(value, name)
    u = f" {unit}" if unit else ""
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InputError(f"{name} must be {'non-negative' if allow_zero else 'positive'} and finite, "
                         f"got {value!r}{u}")
    if maximum is not None and v > maximum:
        raise InputError(f"{name} = {v:g}{u} is above the limit of {maximum:g}{u}")
    return v


def check_int(value, name, *, minimum=None, maximum=None):
    """A whole number within ``[minimum, maximum]`` (either bound may be None)."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, str, float)):
        raise InputError(f"{name} must be a whole number, got {value!r}")
    try:
        v = int(value)
        if isinstance(value, float) and v != value:
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{name} must be a whole number, got {value!r}") from None
    if minimum is not None and v < minimum:
        raise InputError(f"{name} must be at least {minimum}, got {v}")
    if maximum is not None and v > maximum:
        raise InputError(f"{name} = {v} is above the limit of {maximum}")
    return v


def _number(value, name):
    if isinstance(value, bool):
        raise InputError(f"{name} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
