"""The one memory and time budget every request is checked against before the work starts.

Rule: a request (a file to read, an option that sizes an allocation or a loop) whose
estimated need is above the budget is refused up front with one line naming what was
asked, the estimate and the limit (:class:`~afmscan._shared.errors.ResourceLimitError`,
exit status 2 on the command line). Nothing is allocated or looped over first.

The limits, in this order of precedence:

1. ``afmscan --max-memory 8GiB --max-time 2h COMMAND ...`` (sets the two variables below
   for the run);
2. the environment variables ``AFMSCAN_MAX_MEMORY`` (bytes, or with a unit: ``8GiB``,
   ``500MB``) and ``AFMSCAN_MAX_TIME`` (seconds, or ``90s``, ``30min``, ``2h``);
3. the defaults :data:`DEFAULT_MAX_MEMORY_BYTES` (4 GiB) and :data:`DEFAULT_MAX_SECONDS`
   (1 hour).

Estimates are deliberately simple (counts of values times their size, counts of samples
times a measured cost) and err on the large side; the call sites say what they count.
"""

from __future__ import annotations

import math
import os
import re
import time

from .errors import InputError, ResourceLimitError

__all__ = ["DEFAULT_MAX_MEMORY_BYTES", "DEFAULT_MAX_SECONDS", "MEMORY_ENV", "TIME_ENV", "max_memory_bytes",
           "max_seconds", "check_budget", "Deadline", "parse_bytes", "parse_seconds", "format_bytes", "format_seconds"]

#: Default memory budget of one request: 4 GiB (the machine this was built on has 24 GiB
#: shared by several jobs).
DEFAULT_MAX_MEMORY_BYTES = 4 << 30
#: Default time budget of one request: one hour of computation.
DEFAULT_MAX_SECONDS = 3600.0
#: Environment variable overriding the memory budget.
MEMORY_ENV = "AFMSCAN_MAX_MEMORY"
#: Environment variable overriding the time budget.
TIME_ENV = "AFMSCAN_MAX_TIME"

_BYTE_UNITS = {"": 1, "b": 1, "kb": 1e3, "mb": 1e6, "gb": 1e9, "tb": 1e12,
               "kib": 1 << 10, "mib": 1 << 20, "gib": 1 << 30, "tib": 1 << 40}
_TIME_UNITS = {"": 1.0, "s": 1.0, "min": 60.0, "h": 3600.0, "ms": 1e-3}


def _split(text, what):
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([A-Za-z]*)\s*", str(text))
    if not m:
        raise InputError(f"{what}: cannot read {text!r}; write e.g. 8GiB or 2h")
    try:
        return float(m.group(1)), m.group(2).lower()
    except ValueError:
        raise InputError(f"{what}: cannot read {text!r} as a number") from None


def parse_bytes(text, what="--max-memory"):
    """``"8GiB"`` -> 8589934592 (also plain byte counts, ``MB``, ``GB``, ``KiB``...)."""
    v, u = _split(text, what)
    if u not in _BYTE_UNITS:
        raise InputError(f"{what}: unknown unit {u!r} in {text!r}; use B, kB, MB, GB, KiB, MiB, GiB")
    b = v * _BYTE_UNITS[u]
    if not (math.isfinite(b) and b > 0):
        raise InputError(f"{what} must be a positive, finite size, got {text!r}")
    return int(b)


def parse_seconds(text, what="--max-time"):
    """``"2h"`` -> 7200.0 (also ``s``, ``min``, ``ms`` and plain seconds)."""
    v, u = _split(text, what)
    if u not in _TIME_UNITS:
        raise InputError(f"{what}: unknown unit {u!r} in {text!r}; use s, min or h")
    s = v * _TIME_UNITS[u]
    if not (math.isfinite(s) and s > 0):
        raise InputError(f"{what} must be a positive, finite duration, got {text!r}")
    return s


def max_memory_bytes():
    """The memory budget in force (``AFMSCAN_MAX_MEMORY`` or 4 GiB)."""
    env = os.environ.get(MEMORY_ENV)
    return parse_bytes(env, MEMORY_ENV) if env else DEFAULT_MAX_MEMORY_BYTES


def max_seconds():
    """The time budget in force (``AFMSCAN_MAX_TIME`` or one hour)."""
    env = os.environ.get(TIME_ENV)
    return parse_seconds(env, TIME_ENV) if env else DEFAULT_MAX_SECONDS


def format_bytes(n):
    """``4294967296`` -> ``"4 GiB"``."""
    n = float(n)
    for unit, f in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= f:
            return f"{n / f:.3g} {unit}"
    return f"{n:.0f} B"


def format_seconds(s):
    """``7200`` -> ``"2 h"``."""
    s = float(s)
    if not math.isfinite(s):
        return "forever"
    if s >= 3600:
        return f"{s / 3600:.3g} h"
    if s >= 60:
        return f"{s / 60:.3g} min"
    return f"{s:.3g} s"


def check_budget(bytes_needed=0, seconds_needed=0, what="this request"):
    """Refuse a request whose estimated memory or time is above the budget.

    Parameters
    ----------
    bytes_needed : float
        Estimated peak memory in bytes (``inf``/NaN count as over the budget).
    seconds_needed : float
        Estimated computation time in seconds.
    what : str
        The request, for the message: the option and its value, or the file and what its
        header asks for (e.g. ``"--horizon 10000"``, ``"x.nid (GroupCount 1000000000)"``).

    Raises
    ------
    ResourceLimitError
        With one line: what was asked, the estimate, the limit, and how to raise it.
    """
    mem, sec = max_memory_bytes(), max_seconds()
    b, s = float(bytes_needed), float(seconds_needed)
    if not b <= mem:          # also catches NaN
        raise ResourceLimitError(
            f"{what} would need about {format_bytes(b) if math.isfinite(b) else 'unbounded'} of memory, "
            f"above the budget of {format_bytes(mem)} (raise it with afmscan --max-memory or {MEMORY_ENV})")
    if not s <= sec:
        raise ResourceLimitError(
            f"{what} would take about {format_seconds(s)}, above the time budget of {format_seconds(sec)} "
            f"(raise it with afmscan --max-time or {TIME_ENV})")


class Deadline:
    """The time budget of one request as a point in time, checked from inside its loops.

    A reader makes one when it starts (``Deadline(f"reading {name}")``) and calls
    :meth:`check` in its decode loops (per strip, per chunk, per thousands of components),
    so that ``--max-time`` stops a slow read with one line instead of letting it run on.

    Parameters
    ----------
    what : str
        The request, for the message (e.g. ``"reading scan.tif"``).
    seconds : float, optional
        The limit; default :func:`max_seconds` (``--max-time`` / ``AFMSCAN_MAX_TIME``).
    """

    def __init__(self, what, seconds=None):
        self.what = what
        self.seconds = max_seconds() if seconds is None else float(seconds)
        self.start = time.monotonic()
        self.end = self.start + self.seconds

    def check(self):
        """Raise :class:`ResourceLimitError` once the time budget has run out."""
        now = time.monotonic()
        if now > self.end:
            raise ResourceLimitError(
                f"{self.what}: stopped after {format_seconds(now - self.start)}, over the time budget of "
                f"{format_seconds(self.seconds)} (raise it with afmscan --max-time or {TIME_ENV})")
