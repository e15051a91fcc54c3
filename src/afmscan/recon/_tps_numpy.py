"""Pure-numpy twin of :mod:`afmscan.recon._tps_kernel` (same functions, same results)."""

from __future__ import annotations

import numpy as np
from scipy import sparse


def residual(x, d, S, lam, Ev, Eh, pad, b, beta, out):
    """out = β b - K x (see :func:`._tps_kernel.residual`)."""
    h, w = x.shape
    pad[2:-2, 2:-2] = x

    def at(di, dj):
        return pad[2 + di:2 + di + h, 2 + dj:2 + dj + w]

    e = (Ev[:, 2:3] + Eh[2][None, :]) * x
    for k in (-2, -1, 1, 2):
        e = e + Ev[:, 2 + k, None] * at(k, 0) + Eh[2 + k][None, :] * at(0, k)
    e = lam * e
    for k in (-1, 0, 1):
        row = 0.0
        for m in (-1, 0, 1):
            row = row + Eh[6 + m][None, :] * at(k, m)
        e = e + 2.0 * lam * Ev[:, 6 + k, None] * row
    out[...] = beta * b - d * x - e
    if S.shape[2] == h:
        for a in range(3):
            for c in range(3):
                if a != 1 or c != 1:
                    out -= S[a, c] * at(a - 1, c - 1)


def band_update(r, dinv, l1, l2, x, omega, out):
    """out = x + ω M^{-1} r (see :func:`._tps_kernel.band_update`); ``r[:H]`` is overwritten."""
    h = dinv.shape[0]
    for i in range(h):
        r[i] -= l1[i] * r[i - 1] + l2[i] * r[i - 2]
    for i in range(h - 1, -1, -1):
        r[i] = dinv[i] * r[i] - (l1[i + 1] * r[i + 1] + l2[i + 2] * r[i + 2])
    out[...] = x + omega * r[:h]


def band_factor(diag, off1, off2, dinv, l1, l2):
    """``L D L^T`` of the pentadiagonal column blocks, vectorised over the columns (see
    :func:`._tps_kernel.band_factor`); writes ``dinv = 1 / D``, ``l1``, ``l2``."""
    h, w = diag.shape
    dd = np.empty((h, w))
    f1 = np.zeros((h + 2, w))
    f2 = np.zeros((h + 2, w))
    dd[0] = diag[0]
    if h > 1:
        f1[1] = off1[0] / dd[0]
        dd[1] = diag[1] - f1[1] * f1[1] * dd[0]
    for i in range(2, h):
        u2 = off2[i - 2] / dd[i - 2]
        u1 = (off1[i - 1] - u2 * f1[i - 1] * dd[i - 2]) / dd[i - 1]
        dd[i] = diag[i] - u1 * u1 * dd[i - 1] - u2 * u2 * dd[i - 2]
        f1[i] = u1
        f2[i] = u2
    dinv[...] = 1.0 / dd
    l1[...] = f1
    l2[...] = f2


def _csr(a, j, v, n_cols):
    return sparse.csr_matrix((v, j, a), shape=(a.size - 1, n_cols))


def restrict(ra, rj, rv, ca, cj, cv, r, tmp, out):
    """``out = P_r^T r P_c`` (see :func:`._tps_kernel.restrict`)."""
    out[...] = (_csr(ca, cj, cv, r.shape[1]) @ (_csr(ra, rj, rv, r.shape[0]) @ r).T).T


def prolong_add(ra, rj, rv, ca, cj, cv, ec, tmp, row, x):
    """``x += P_r ec P_c^T`` (see :func:`._tps_kernel.prolong_add`)."""
    x += _csr(ra, rj, rv, ec.shape[0]) @ (_csr(ca, cj, cv, ec.shape[1]) @ ec.T).T


def accumulate_stencil(r0, c0, fr, fc, S):
    """``S += A^T A`` of bilinear samples as a ``(3, 3, H, W)`` stencil, diagonal included (see
    :func:`._tps_kernel.accumulate_stencil`): one ``np.bincount`` over the 16 weight products."""
    _, _, h, w = S.shape
    wr = (1.0 - fr, fr)
    wc = (1.0 - fc, fc)
    idx, val = [], []
    for a in (0, 1):
        for b in (0, 1):
            pix = (r0 + a) * w + (c0 + b)
            wab = wr[a] * wc[b]
            for a2 in (0, 1):
                for b2 in (0, 1):
                    idx.append(((a2 - a + 1) * 3 + (b2 - b + 1)) * (h * w) + pix)
                    val.append(wab * wr[a2] * wc[b2])
    S += np.bincount(np.concatenate(idx), weights=np.concatenate(val),
                     minlength=9 * h * w).reshape(3, 3, h, w)


def cg_update(x, r, r_old, p, kp, alpha, r32):
    """One conjugate-gradient step's vector updates (see :func:`._tps_kernel.cg_update`)."""
    r_old[...] = r
    x += alpha * p
    r -= alpha * kp
    r32[...] = r


def cg_direction(p, z, beta):
    """``p = β p + z`` (see :func:`._tps_kernel.cg_direction`)."""
    p *= beta
    p += z
