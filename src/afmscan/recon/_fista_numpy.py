"""Pure-numpy twin of :mod:`afmscan.recon._fista_kernel` (same function, same results)."""

from __future__ import annotations

import numpy as np


def fista_step(g, c, z, thr, beta):
    """Soft threshold and momentum, in place (see :func:`._fista_kernel.fista_step`)."""
    cn = np.abs(g)
    cn -= thr
    np.maximum(cn, 0.0, out=cn)
    np.copysign(cn, g, out=cn)
    dv = cn - c
    d2 = float(np.dot(dv.ravel().astype(np.float64), dv.ravel().astype(np.float64)))
    c2 = float(np.dot(cn.ravel().astype(np.float64), cn.ravel().astype(np.float64)))
    np.multiply(dv, beta, out=z)
    z += cn
    c[...] = cn
    return d2, c2
