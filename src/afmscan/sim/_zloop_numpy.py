"""Plain-numpy twin of :mod:`afmscan.sim._zloop_kernel` (the same recursion, in Python)."""

from __future__ import annotations

import numpy as np

__all__ = ["first_order_lag", "descent_limited_lag"]


def first_order_lag(h, a, prev):
    """``y(k) = a h(k) + (1 - a) y(k-1)``, ``y(-1) = prev``."""
    h = np.asarray(h, float)
    out = np.empty_like(h)
    c = -(a - 1.0)
    z = (1.0 - a) * prev
    for k in range(h.shape[0]):
        y = a * h[k] + z
        out[k] = y
        z = c * y
    return out


def descent_limited_lag(h, a, prev, max_drop):
    """The same lag with each sample's fall bounded: ``y(k) = y(k-1) + max(a (h(k) - y(k-1)), -max_drop)``."""
    h = np.asarray(h, float)
    out = np.empty_like(h)
    y = prev
    for k in range(h.shape[0]):
        step = a * (h[k] - y)
        if step < -max_drop:
            step = -max_drop
        y = y + step
        out[k] = y
    return out
