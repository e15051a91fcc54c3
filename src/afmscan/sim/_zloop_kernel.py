"""Numba kernel of the z loop's first-order lag; the numpy twin is :mod:`afmscan.sim._zloop_numpy`.

Written by hand (one multiply-add per sample) instead of ``scipy.signal.lfilter`` so that a
scan does not import ``scipy.signal`` (0.5-1 s of import, with ``scipy.stats``) for one
recursion. No fastmath: the same operations in the same order as ``lfilter``'s transposed
direct form, so the recorded heights are bit for bit those of before.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["first_order_lag", "descent_limited_lag"]


@nb.njit(cache=True)
def first_order_lag(h, a, prev):
    """``y(k) = a h(k) + (1 - a) y(k-1)``, ``y(-1) = prev``."""
    out = np.empty_like(h)
    c = -(a - 1.0)
    z = (1.0 - a) * prev
    for k in range(h.shape[0]):
        y = a * h[k] + z
        out[k] = y
        z = c * y
    return out


@nb.njit(cache=True)
def descent_limited_lag(h, a, prev, max_drop):
    """The same lag with each sample's fall bounded: ``y(k) = y(k-1) + max(a (h(k) - y(k-1)), -max_drop)``."""
    out = np.empty_like(h)
    y = prev
    for k in range(h.shape[0]):
        step = a * (h[k] - y)
        if step < -max_drop:
            step = -max_drop
        y = y + step
        out[k] = y
    return out
