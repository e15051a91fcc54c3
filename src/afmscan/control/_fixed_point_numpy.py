"""Plain-numpy twin of :mod:`afmscan.control._fixed_point_kernel` (same function, same integers).

Only int64 arithmetic, vectorised over the batch of QPs; tests check it against the
kernel bit for bit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fgm_fixed_batch", "round_shift"]


def round_shift(x, s):
    """``x / 2^s`` rounded half up, in integers (``s < 0`` shifts left)."""
    x = np.asarray(x, np.int64)
    if s > 0:
        return (x + np.int64(1 << (s - 1))) >> np.int64(s)
    if s < 0:
        return x << np.int64(-s)
    return x


def fgm_fixed_batch(M, Phi, Z, U0, ub, b1, b2, sh_M, sh_Phi, sh_b, guard, lo, hi, J):
    """Integer Algorithm 1 for ``len(Z)`` QPs; every iterate, shape (K, J + 1, n).

    Arguments as :func:`afmscan.control._fixed_point_kernel.fgm_fixed_batch`.
    """
    Z = np.asarray(Z, np.int64)
    U = np.array(U0, np.int64)
    K, n = U.shape
    lo = np.int64(lo)
    hi = np.int64(hi)
    g = int(guard)
    # line 1: f = Phi_s z, accumulated at the accumulator format, then rounded/saturated
    prod = np.asarray(Phi, np.int64)[None, :, :] * Z[:, None, :]
    f = np.clip(round_shift(round_shift(prod, sh_Phi).sum(axis=2), g), lo, hi)
    hist = np.empty((K, int(J) + 1, n), np.int64)
    hist[:, 0] = U
    v = U.copy()
    ub = np.asarray(ub, np.int64)[None, :]
    M = np.asarray(M, np.int64)
    for j in range(int(J)):
        # line 3: t = [M  f] [v; -1]
        acc = round_shift(M[None, :, :] * v[:, None, :], sh_M).sum(axis=2) - (f << np.int64(g))
        t = np.clip(round_shift(acc, g), lo, hi)
        # line 4: projection
        Un = np.minimum(np.maximum(t, -ub), ub)
        # line 5: v = [U_new U] [1 + beta; -beta]
        acc = round_shift(Un * np.int64(b1), sh_b) - round_shift(U * np.int64(b2), sh_b)
        v = np.clip(round_shift(acc, g), lo, hi)
        U = Un
        hist[:, j + 1] = U
    return hist
