"""Numba kernels for visit ordering (greedy nearest neighbour, 2-opt with neighbour lists).

Plain-numpy twins for the tests live in :mod:`afmscan.plan._ordering_numpy`. Written by hand:
a TSP package would be one more dependency for a few dozen lines, and the instances here
(up to ~30 000 targets) need an O(n K) 2-opt that general-purpose solvers do not expose.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["greedy_order", "two_opt"]


@nb.njit(cache=True)
def greedy_order(starts, ends, origin):
    """Visit next the unvisited target whose start is nearest the current end point.

    Parameters
    ----------
    starts, ends : ndarray (n, 2)
        Where each target begins and ends (a point target has start == end).
    origin : ndarray (2,)
        Where the stage is before the first target.

    Returns
    -------
    order : ndarray of int (n,)
    """
    n = starts.shape[0]
    visited = np.zeros(n, np.bool_)
    order = np.empty(n, np.int64)
    cx, cy = origin[0], origin[1]
    for k in range(n):
        best = -1
        bd = np.inf
        for j in range(n):
            if not visited[j]:
                dx = starts[j, 0] - cx
                dy = starts[j, 1] - cy
                d = dx * dx + dy * dy
                if d < bd:
                    bd = d
                    best = j
        visited[best] = True
        order[k] = best
        cx, cy = ends[best, 0], ends[best, 1]
    return order


@nb.njit(cache=True)
def _dist(p, a, b):
    dx = p[a, 0] - p[b, 0]
    dy = p[a, 1] - p[b, 1]
    return np.sqrt(dx * dx + dy * dy)


@nb.njit(cache=True)
def two_opt(points, order, neighbours, max_passes):
    """Improve an open tour over ``points`` by 2-opt moves restricted to neighbour lists.

    For each tour edge (a, b) and each near neighbour c of a, with d the successor of c,
    replace edges (a, b), (c, d) by (a, c), (b, d) when that shortens the tour (reversing
    the path between). The tour starts at ``order[0]`` and is open (no return edge).

    Parameters
    ----------
    points : ndarray (n, 2)
    order : ndarray of int (n,)
        Initial tour; a modified copy is returned.
    neighbours : ndarray of int (n, K)
        K nearest neighbours of each point (excluding itself).
    max_passes : int

    Returns
    -------
    order : ndarray of int (n,)
    passes : int
    """
    n = order.shape[0]
    order = order.copy()
    pos = np.empty(n, np.int64)
    for i in range(n):
        pos[order[i]] = i
    passes = 0
    improved = True
    while improved and passes < max_passes:
        improved = False
        passes += 1
        for i in range(n - 1):
            a = order[i]
            b = order[i + 1]
            dab = _dist(points, a, b)
            for kk in range(neighbours.shape[1]):
                c = neighbours[a, kk]
                j = pos[c]
                if j <= i + 1 or j >= n - 1:
                    continue
                d = order[j + 1]
                gain = dab + _dist(points, c, d) - _dist(points, a, c) - _dist(points, b, d)
                if gain > 1e-12:
                    # reverse order[i+1 .. j]
                    lo, hi = i + 1, j
                    while lo < hi:
                        t = order[lo]
                        order[lo] = order[hi]
                        order[hi] = t
                        pos[order[lo]] = lo
                        pos[order[hi]] = hi
                        lo += 1
                        hi -= 1
                    improved = True
                    b = order[i + 1]
                    dab = _dist(points, a, b)
    return order, passes
