"""Numba kernels of the thin-plate conjugate-gradient solver (:mod:`afmscan.recon.thin_plate`).

Twin: :mod:`afmscan.recon._tps_numpy` (same names, pure numpy); ``tests/test_recon_kernels.py``
compares them. ``Δ`` is the Neumann Laplacian ``∇^T ∇`` (positive semidefinite:
``(Δx)_ij = Σ_neighbours (x_ij - x_nb)``), diagonal in the DCT-II basis.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def _laplacian(x, out):
    h, w = x.shape
    for i in range(h):
        for j in range(w):
            v = x[i, j]
            a = 0.0
            if i > 0:
                a += v - x[i - 1, j]
            if i < h - 1:
                a += v - x[i + 1, j]
            if j > 0:
                a += v - x[i, j - 1]
            if j < w - 1:
                a += v - x[i, j + 1]
            out[i, j] = a


@njit(cache=True)
def normal_apply(x, d, lam, tmp, out):
    """out = d ∘ x + λ Δ(Δ x); ``tmp`` is a work array shaped like ``x``."""
    _laplacian(x, tmp)
    _laplacian(tmp, out)
    h, w = x.shape
    for i in range(h):
        for j in range(w):
            out[i, j] = d[i, j] * x[i, j] + lam * out[i, j]


@njit(cache=True)
def cg_update(x, r, p, kp, alpha):
    """x += α p; r -= α kp (in place); returns ||r||² (float64 accumulation)."""
    h, w = x.shape
    s = 0.0
    for i in range(h):
        for j in range(w):
            x[i, j] += alpha * p[i, j]
            rv = r[i, j] - alpha * kp[i, j]
            r[i, j] = rv
            s += rv * rv
    return s


@njit(cache=True)
def cg_direction(p, z, beta):
    """p = z + β p (in place)."""
    h, w = p.shape
    for i in range(h):
        for j in range(w):
            p[i, j] = z[i, j] + beta * p[i, j]


@njit(cache=True)
def dot(a, b):
    """Σ a ∘ b with a float64 accumulator."""
    h, w = a.shape
    s = 0.0
    for i in range(h):
        for j in range(w):
            s += a[i, j] * b[i, j]
    return s
