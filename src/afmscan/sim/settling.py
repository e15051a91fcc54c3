"""Settling-time and step-response figures of merit."""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError

__all__ = ["settle_time_relative", "settle_time_absolute", "overshoot", "is_stable"]


def settle_time_relative(t_s, y, target, start, fraction=0.01):
    """Settling time with the paper's relative criterion (default 1 % of the step).

    Parameters
    ----------
    t_s : ndarray
        Sample times, seconds from the step.
    y : ndarray
        Output (any unit).
    target, start : float
        Final and initial setpoint (same unit as ``y``).
    fraction : float
        Band half-width as a fraction of ``|target - start|``.

    Returns
    -------
    float or None
        Time of the first sample after the last one outside the band; ``None`` when the
        last sample is still outside (never settles in the window).

    References
    ----------
    Braker & Pao, Table I (1 % criterion).
    """
    band = fraction * abs(target - start)
    if band <= 0:
        raise InputError("the step has zero size")
    outside = np.nonzero(np.abs(np.asarray(y) - target) > band)[0]
    if outside.size == 0:
        return float(t_s[0])
    last = outside[-1]
    if last >= len(y) - 1:
        return None
    return float(t_s[last + 1])


def settle_time_absolute(t_s, y, target, bound, hold_samples=20):
    """Settling time with an absolute boundary held for a number of samples.

    The hardware μ-path scanner declares a move done when the error has stayed within
    ``bound`` (default 20 nm) for ``hold_samples`` (default 20) consecutive samples; this
    returns the time at which that hold completes, ``None`` if it never does.
    """
    inside = np.abs(np.asarray(y) - target) <= bound
    run = 0
    for k, ok in enumerate(inside):
        run = run + 1 if ok else 0
        if run >= hold_samples:
            return float(t_s[k])
    return None


def overshoot(y, target, start):
    """Peak overshoot beyond ``target`` in the direction of the step, as a fraction of the step."""
    step = target - start
    if step == 0:
        return 0.0
    return float(max(0.0, np.max((np.asarray(y) - target) * np.sign(step)) / abs(step)))


def is_stable(y, target, start, tail_fraction=0.2, tolerance=0.05):
    """Whether the response ends near its target: the last ``tail_fraction`` of the window
    stays within ``tolerance`` of the step size (a diverging or limit-cycling response
    does not)."""
    y = np.asarray(y)
    if not np.all(np.isfinite(y)):
        return False
    tail = y[int(len(y) * (1 - tail_fraction)):]
    return bool(np.max(np.abs(tail - target)) <= tolerance * max(abs(target - start), 1e-12))
