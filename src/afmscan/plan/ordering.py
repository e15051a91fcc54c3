"""Visit orders that keep stage travel short: serpentine, greedy, greedy + 2-opt."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .._shared.errors import InputError
from ._ordering_kernel import greedy_order, two_opt
from .._shared.validate import check_choice

__all__ = ["ORDERINGS", "travel_m", "order_targets"]

ORDERINGS = ("serpentine", "greedy", "greedy+2opt")


def travel_m(starts, ends, order, origin=(0.0, 0.0)):
    """Total straight-line travel between targets visited in ``order`` (metres).

    Counts the moves from the origin to the first start and from each end to the next
    start; the scanning along a μ-path itself is not travel.
    """
    s = np.asarray(starts)[order]
    e = np.asarray(ends)[order]
    prev = np.vstack([np.asarray(origin, float)[None, :], e[:-1]])
    return float(np.sum(np.hypot(*(s - prev).T)))


def _serpentine(starts, band):
    """Rows in bands of ``band`` pixels' height, alternately left-to-right and back."""
    y, x = starts[:, 1], starts[:, 0]
    b = np.floor(y / band + 1e-9).astype(np.int64)
    key_x = np.where(b % 2 == 0, x, -x)
    return np.lexsort((y, key_x, b))


def order_targets(starts_m, ends_m, method="greedy+2opt", origin_m=(0.0, 0.0), band_m=None,
                  neighbours=10, max_passes=50):
    """Order targets so that the stage travels little between them.

    Parameters
    ----------
    starts_m, ends_m : ndarray (n, 2)
        ``(x, y)`` in metres where each target's scan begins and ends (equal for points).
    method : {"serpentine", "greedy", "greedy+2opt"}
        Row bands scanned alternately left-right and right-left; nearest next start;
        or nearest next start improved by 2-opt on the targets' mid points (kept only if
        the true end-to-start travel gets shorter).
    origin_m : (float, float)
        Stage position before the first target.
    band_m : float, optional
        Band height for ``serpentine`` (default: the median spacing of the targets).

    Returns
    -------
    order : ndarray of int
    """
    starts = np.ascontiguousarray(starts_m, float)
    ends = np.ascontiguousarray(ends_m, float)
    if starts.ndim != 2 or starts.shape[1] != 2 or starts.shape != ends.shape:
        raise InputError("starts_m and ends_m must both have shape (n, 2)")
    n = len(starts)
    if n == 0:
        return np.zeros(0, np.int64)
    check_choice("ordering", method, ORDERINGS)
    origin = np.asarray(origin_m, float)
    if method == "serpentine":
        if band_m is None:
            span = np.ptp(starts, axis=0)
            band_m = max(float(np.sqrt(max(span[0], 1e-12) * max(span[1], 1e-12) / n)), 1e-12)
        return _serpentine(starts, band_m)
    order = greedy_order(starts, ends, origin)
    if method == "greedy" or n < 4:
        return order
    mids = 0.5 * (starts + ends)
    k = min(neighbours, n - 1)
    _, nb_idx = cKDTree(mids).query(mids, k=k + 1)
    improved, _ = two_opt(mids, order, np.ascontiguousarray(nb_idx[:, 1:], dtype=np.int64), max_passes)
    if travel_m(starts, ends, improved, origin) < travel_m(starts, ends, order, origin):
        return improved
    return order
