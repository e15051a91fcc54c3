"""Plain-numpy twins of :mod:`afmscan.plan._ordering_kernel` (same entry points, for tests and small instances)."""

from __future__ import annotations

import numpy as np

__all__ = ["greedy_order", "two_opt"]


def greedy_order(starts, ends, origin):
    """Twin of :func:`afmscan.plan._ordering_kernel.greedy_order`."""
    n = len(starts)
    left = np.ones(n, bool)
    order = np.empty(n, np.int64)
    cur = np.asarray(origin, float)
    for k in range(n):
        d = np.where(left, np.sum((starts - cur) ** 2, axis=1), np.inf)
        j = int(np.argmin(d))
        order[k] = j
        left[j] = False
        cur = ends[j]
    return order


def two_opt(points, order, max_passes=50):
    """Full 2-opt on an open tour over all pairs (the kernel's :func:`~afmscan.plan._ordering_kernel.two_opt`
    searches neighbour lists only); returns the order."""
    order = list(order)
    n = len(order)

    def d(a, b):
        return float(np.hypot(*(points[a] - points[b])))
    for _ in range(max_passes):
        improved = False
        for i in range(n - 2):
            for j in range(i + 2, n - 1):
                a, b, c, e = order[i], order[i + 1], order[j], order[j + 1]
                if d(a, b) + d(c, e) - d(a, c) - d(b, e) > 1e-12:
                    order[i + 1:j + 1] = order[i + 1:j + 1][::-1]
                    improved = True
        if not improved:
            break
    return np.array(order)
