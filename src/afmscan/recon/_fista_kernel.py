"""Numba kernel of the FISTA step of :mod:`afmscan.recon.dct_bp` (one fused pass).

Twin: :mod:`afmscan.recon._fista_numpy` (same names, pure numpy); ``tests/recon/test_admm_kernel.py``
compares them.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, fastmath=True, nogil=True)
def fista_step(g, c, z, thr, beta):
    """Soft threshold and momentum, in place.

    ``c_new = sign(g) max(|g| - thr, 0)``, ``z = c_new + β (c_new - c)``, ``c = c_new``.
    Returns ``(||c_new - c||², ||c_new||²)`` (float64 accumulation). ``fastmath`` lets the two
    sums be reassociated (vectorised: 3.5x faster at 512²); every value is finite. The
    threshold stays in the input's precision (``a * 0``, not the float64 literal ``0.0``).
    """
    h, w = g.shape
    d2 = 0.0
    c2 = 0.0
    for i in range(h):
        for j in range(w):
            gv = g[i, j]
            a = abs(gv) - thr[i, j]
            cn = math.copysign(a if a > 0 else a * 0, gv)
            dv = cn - c[i, j]
            d2 += dv * dv
            c2 += cn * cn
            z[i, j] = cn + beta * dv
            c[i, j] = cn
    return d2, c2
