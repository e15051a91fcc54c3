"""Pure-numpy twin of :mod:`afmscan.recon._tps_kernel` (same functions, same results)."""

from __future__ import annotations

import numpy as np


def reflect_pad(x, pad):
    """pad[2:-2, 2:-2] = x with two half-sample-reflected ghost cells per side."""
    pad[...] = np.pad(x, 2, mode="symmetric") if min(x.shape) >= 2 else np.pad(x, 2, mode="edge")


def _stencil_add(pad, S, out):
    h, w = out.shape
    for a in range(3):
        for b in range(3):
            if a == 1 and b == 1:
                continue
            out += S[a, b] * pad[1 + a:1 + a + h, 1 + b:1 + b + w]


def laplacian_apply(x, d, S, lam, pad, out):
    """out = d ∘ x + S ⋆ x + λ Δ_N² x (see :func:`._tps_kernel.laplacian_apply`)."""
    h, w = x.shape
    reflect_pad(x, pad)
    c = pad[2:2 + h, 2:2 + w]
    n1 = pad[1:1 + h, 2:2 + w] + pad[3:3 + h, 2:2 + w] + pad[2:2 + h, 1:1 + w] + pad[2:2 + h, 3:3 + w]
    dg = pad[1:1 + h, 1:1 + w] + pad[1:1 + h, 3:3 + w] + pad[3:3 + h, 1:1 + w] + pad[3:3 + h, 3:3 + w]
    n2 = pad[0:h, 2:2 + w] + pad[4:4 + h, 2:2 + w] + pad[2:2 + h, 0:w] + pad[2:2 + h, 4:4 + w]
    out[...] = d * x + lam * (20.0 * c - 8.0 * n1 + 2.0 * dg + n2)
    if S.shape[2] == h:
        _stencil_add(pad, S, out)


def laplacian_residual(x, d, S, lam, pad, b, out):
    """out = b - K x, K as in :func:`laplacian_apply`."""
    laplacian_apply(x, d, S, lam, pad, out)
    out[...] = b - out


def thin_plate_residual(x, d, S, lam, pad, b, out):
    """out = b - K x, K as in :func:`thin_plate_apply`."""
    thin_plate_apply(x, d, S, lam, pad, out)
    out[...] = b - out


def thin_plate_apply(x, d, S, lam, pad, out):
    """out = d ∘ x + S ⋆ x + λ T x (see :func:`._tps_kernel.thin_plate_apply`)."""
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
    if S.shape[2] == x.shape[0]:
        reflect_pad(x, pad)
        _stencil_add(pad, S, out)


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


def prolong_add(xc, i0r, i1r, fr, i0c, i1c, fc, tmp, out):
    """out += P xc: bilinear interpolation of the coarse image at the fine pixels."""
    gr = fr[:, None].astype(out.dtype)
    gc = fc[None, :].astype(out.dtype)
    top = xc[i0r][:, i0c] + gc * (xc[i0r][:, i1c] - xc[i0r][:, i0c])
    bot = xc[i1r][:, i0c] + gc * (xc[i1r][:, i1c] - xc[i1r][:, i0c])
    out += top + gr * (bot - top)


def restrict(r, i0r, i1r, fr, i0c, i1c, fc, tmp, outc):
    """outc = P^T r (the exact adjoint of :func:`prolong_add`); ``tmp`` unused."""
    outc[...] = 0
    gr = fr[:, None]
    gc = fc[None, :]
    hc, wc = outc.shape
    flat = outc.reshape(-1)
    for rows, wr in ((i0r, 1.0 - gr), (i1r, gr)):
        for cols, wcol in ((i0c, 1.0 - gc), (i1c, gc)):
            idx = (rows[:, None] * wc + cols[None, :]).ravel()
            np.add.at(flat, idx, (wr * wcol * r).ravel().astype(outc.dtype))


def band_setup(d, s_down, lam, av0, av1, av2, bv0, bv1, ah0, bh0, dinv, l1, l2):
    """Build and factor the pentadiagonal column blocks (see :func:`._tps_kernel.band_setup`)."""
    h = d.shape[0]
    dm1 = np.zeros(d.shape[1])
    dm2 = np.zeros(d.shape[1])
    lm1 = np.zeros(d.shape[1])
    for i in range(h):
        a0 = d[i] + lam * (av0[i] + 2.0 * bv0[i] * bh0 + ah0)
        u2 = lam * av2[i - 2] / dm2 if i >= 2 else np.zeros_like(dm1)
        if i >= 1:
            c = lam * (av1[i - 1] + 2.0 * bv1[i - 1] * bh0)
            if s_down.shape[0] == h:
                c = c + s_down[i - 1]
            u1 = (c - u2 * lm1 * dm2) / dm1
        else:
            u1 = np.zeros_like(dm1)
        dd = a0 - u1 * u1 * dm1 - u2 * u2 * dm2
        dinv[i] = 1.0 / dd
        l1[i] = u1
        l2[i] = u2
        dm2, dm1, lm1 = dm1, dd, u1


def band_update(r, dinv, l1, l2, x, omega, out):
    """out = x + ω M^{-1} r (see :func:`._tps_kernel.band_update`); ``r`` is overwritten."""
    h = r.shape[0]
    for i in range(1, h):
        r[i] -= l1[i] * r[i - 1] + (l2[i] * r[i - 2] if i >= 2 else 0.0)
    r *= dinv
    for i in range(h - 2, -1, -1):
        r[i] -= l1[i + 1] * r[i + 1] + (l2[i + 2] * r[i + 2] if i <= h - 3 else 0.0)
    out[...] = x + omega * r


def accumulate_stencil(r0, c0, fr, fc, d, S):
    """Add ``w w^T`` of every bilinear sample to ``(d, S)`` (see :func:`._tps_kernel.accumulate_stencil`)."""
    wr = (1.0 - fr, fr)
    wc = (1.0 - fc, fc)
    for a in (0, 1):
        for b in (0, 1):
            for a2 in (0, 1):
                for b2 in (0, 1):
                    v = wr[a] * wc[b] * wr[a2] * wc[b2]
                    if a == a2 and b == b2:
                        np.add.at(d, (r0 + a, c0 + b), v)
                    else:
                        np.add.at(S, (a2 - a + 1, b2 - b + 1, r0 + a, c0 + b), v)
