"""Pure-numpy twin of :mod:`afmscan.recon._tps_kernel` (same functions, same results)."""

from __future__ import annotations

import numpy as np


def _laplacian(x, out):
    out[...] = 0
    d = x[1:] - x[:-1]
    out[1:] += d
    out[:-1] -= d
    d = x[:, 1:] - x[:, :-1]
    out[:, 1:] += d
    out[:, :-1] -= d


def normal_apply(x, d, lam, tmp, out):
    """out = d ∘ x + λ Δ(Δ x); ``tmp`` is a work array shaped like ``x``."""
    _laplacian(x, tmp)
    _laplacian(tmp, out)
    out *= lam
    out += d * x


def cg_update(x, r, p, kp, alpha):
    """x += α p; r -= α kp (in place); returns ||r||² (float64 accumulation)."""
    x += alpha * p
    r -= alpha * kp
    return float(np.dot(r.ravel().astype(np.float64), r.ravel().astype(np.float64)))


def cg_direction(p, z, beta):
    """p = z + β p (in place)."""
    p *= beta
    p += z


def dot(a, b):
    """Σ a ∘ b with a float64 accumulator."""
    return float(np.dot(a.ravel().astype(np.float64), b.ravel().astype(np.float64)))
