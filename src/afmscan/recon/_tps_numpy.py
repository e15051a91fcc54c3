"""Pure-numpy twin of :mod:`afmscan.recon._tps_kernel` (same functions, same results)."""

from __future__ import annotations

import numpy as np


def normal_apply(x, d, lam, tmp, out):
    """out = d ∘ x + λ T x (see :func:`._tps_kernel.normal_apply`)."""
    out[...] = d * x
    v = lam * (x[:-2] - 2.0 * x[1:-1] + x[2:])
    out[:-2] += v
    out[1:-1] -= 2.0 * v
    out[2:] += v
    v = lam * (x[:, :-2] - 2.0 * x[:, 1:-1] + x[:, 2:])
    out[:, :-2] += v
    out[:, 1:-1] -= 2.0 * v
    out[:, 2:] += v
    v = 2.0 * lam * (x[:-1, :-1] - x[:-1, 1:] - x[1:, :-1] + x[1:, 1:])
    out[:-1, :-1] += v
    out[:-1, 1:] -= v
    out[1:, :-1] -= v
    out[1:, 1:] += v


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


def jacobi_update(x, b, kx, inv_diag, omega):
    """x += ω inv_diag ∘ (b - kx) (in place)."""
    x += omega * inv_diag * (b - kx)


def prolong_add(xc, i0r, i1r, fr, i0c, i1c, fc, out):
    """out += P xc: bilinear interpolation of the coarse image at the fine pixels."""
    gr = fr[:, None].astype(out.dtype)
    gc = fc[None, :].astype(out.dtype)
    top = xc[i0r][:, i0c] + gc * (xc[i0r][:, i1c] - xc[i0r][:, i0c])
    bot = xc[i1r][:, i0c] + gc * (xc[i1r][:, i1c] - xc[i1r][:, i0c])
    out += top + gr * (bot - top)


def restrict(r, i0r, i1r, fr, i0c, i1c, fc, outc):
    """outc = P^T r (the exact adjoint of :func:`prolong_add`)."""
    outc[...] = 0
    gr = fr[:, None]
    gc = fc[None, :]
    hc, wc = outc.shape
    flat = outc.reshape(-1)
    for rows, wr in ((i0r, 1.0 - gr), (i1r, gr)):
        for cols, wcol in ((i0c, 1.0 - gc), (i1c, gc)):
            idx = (rows[:, None] * wc + cols[None, :]).ravel()
            np.add.at(flat, idx, (wr * wcol * r).ravel().astype(outc.dtype))


def _laplacian(x):
    out = np.zeros_like(x)
    dv = x[1:] - x[:-1]
    out[1:] += dv
    out[:-1] -= dv
    dv = x[:, 1:] - x[:, :-1]
    out[:, 1:] += dv
    out[:, :-1] -= dv
    return out


def laplacian_apply(x, d, lam, tmp, out):
    """out = d ∘ x + λ Δ(Δx), Δ the Neumann Laplacian (``tmp`` unused)."""
    out[...] = d * x + lam * _laplacian(_laplacian(x))
