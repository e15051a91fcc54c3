"""Numba kernel of the integer Algorithm 1; the numpy twin is
:mod:`afmscan.control._fixed_point_numpy` (tests check they agree bit for bit).

Only int64 arithmetic: exact products, rounding right shifts (round half up), saturation
to the word's range. No floating point anywhere in the loop, so no fastmath concerns.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["fgm_fixed_batch", "rshift_round"]


@nb.njit(cache=True, inline="always")
def rshift_round(x, s):
    """``x / 2^s`` rounded half up (``s <= 0``: shift left)."""
    if s > 0:
        return (x + (np.int64(1) << (s - 1))) >> s
    if s < 0:
        return x << (-s)
    return x


@nb.njit(cache=True, inline="always")
def _sat(x, lo, hi):
    if x > hi:
        return hi
    if x < lo:
        return lo
    return x


@nb.njit(cache=True)
def fgm_fixed_batch(M, Phi, Z, U0, ub, b1, b2, sh_M, sh_Phi, sh_b, guard, lo, hi, J):
    """Integer Algorithm 1 for ``len(Z)`` QPs; returns every iterate, shape (K, J + 1, n).

    Parameters
    ----------
    M : int64 (n, n)          ``I - H/L`` in its format
    Phi : int64 (n, n_s)      ``Phi T^-1 / (L c)`` in its format
    Z : int64 (K, n_s)        scaled states
    U0 : int64 (K, n)         initial iterates (inside the box)
    ub : int64 (n,)           box bounds in iterate units
    b1, b2 : int              ``1 + beta`` and ``beta`` in their format
    sh_M, sh_Phi, sh_b : int  rounding shifts from each product to the accumulator
    guard : int               accumulator's extra fraction bits
    lo, hi : int              saturation limits of a data word
    J : int                   iterations
    """
    K = Z.shape[0]
    n = M.shape[0]
    ns = Phi.shape[1]
    hist = np.empty((K, J + 1, n), np.int64)
    f = np.empty(n, np.int64)
    U = np.empty(n, np.int64)
    v = np.empty(n, np.int64)
    Un = np.empty(n, np.int64)
    g = np.int64(guard)
    for k in range(K):
        for i in range(n):
            acc = np.int64(0)
            for c in range(ns):
                acc += rshift_round(Phi[i, c] * Z[k, c], sh_Phi)
            f[i] = _sat(rshift_round(acc, g), lo, hi)
        for i in range(n):
            U[i] = U0[k, i]
            v[i] = U0[k, i]
            hist[k, 0, i] = U[i]
        for j in range(J):
            for i in range(n):
                acc = -(f[i] << g)
                for c in range(n):
                    acc += rshift_round(M[i, c] * v[c], sh_M)
                t = _sat(rshift_round(acc, g), lo, hi)
                Un[i] = _sat(t, -ub[i], ub[i])
            for i in range(n):
                acc = rshift_round(Un[i] * b1, sh_b) - rshift_round(U[i] * b2, sh_b)
                v[i] = _sat(rshift_round(acc, g), lo, hi)
                U[i] = Un[i]
                hist[k, j + 1, i] = U[i]
    return hist
