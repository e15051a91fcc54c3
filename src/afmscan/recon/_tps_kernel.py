"""Numba kernels of the thin-plate multigrid solver (:mod:`afmscan.recon.thin_plate`).

Twin: :mod:`afmscan.recon._tps_numpy` (same names, pure numpy);
``tests/recon/test_tps_kernel.py`` compares them. ``fastmath`` only lets sums be reassociated
(vectorised); every value is finite. ``nogil``: ``afmscan image`` runs its equal-time
raster in a second thread beside the reconstruction.

The operator kernels, each compiled for one working precision (float32; compile time is paid
on a first run): the operator of one multigrid level is ``K x = d ∘ x + S ⋆ x + λ E x``,
``d`` the diagonal of the data term ``A^T A``, ``S`` its off-diagonal part as a 3 x 3
stencil per pixel (shape ``(3, 3, H, W)``, ``S[a, b, i, j]`` couples pixel ``(i, j)`` with
``(i + a - 1, j + b - 1)``, zero towards off-grid neighbours; an empty ``(3, 3, 0, 0)``
array when the samples are at pixel centres and ``A^T A`` is diagonal) and ``E`` the
bending energy in the separable form ``E = A ⊗ I + 2 B ⊗ B + I ⊗ A`` (both energies of
:mod:`.thin_plate` have it). ``Ev`` (shape ``(H, 8)``) holds the rows of the 1-D factors down
a column: ``Ev[i, 2 + k] = A[i, i + k]`` for ``k = -2..2`` and ``Ev[i, 6 + k] = B[i, i + k]``
for ``k = -1..1`` (zero where ``i + k`` is off the grid); ``Eh`` (shape ``(8, W)``, the
transposed layout) the same along a row. The image is read from a zero-padded copy (two ghost cells a side), so the
loop has no branches.

The other kernels (issue 27, ``auto`` at 512² <= 1 s) do steps that were numpy/scipy before,
without fastmath, in those steps' order and precision, so that they give the same bits as their
twins (``tests/recon/test_auto_speed_kernels.py``): the column blocks' factor (``band_factor``),
the grid transfers (``restrict``, ``prolong_add``), the coarse data stencils
(``accumulate_stencil``) and the conjugate-gradient vector updates (``cg_update``,
``cg_direction``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, fastmath=True, nogil=True)
def residual(x, d, S, lam, Ev, Eh, pad, b, beta, out):
    """out = β b - K x, K as in the module docstring (``β = 0``: ``out = -K x``).

    ``pad``: work array of shape ``(H + 4, W + 4)`` whose border ring of width 2 is zero
    (only its interior is written here). One pass over the image (the stencil ``S`` fused
    in when there is one): ``Eh`` is ``(8, W)`` so that its loads are contiguous.
    """
    h, w = x.shape
    for i in range(h):
        for j in range(w):
            pad[i + 2, j + 2] = x[i, j]
    has_s = S.shape[2] == h
    for i in range(h):
        a = i + 2
        vm2, vm1, v0, vp1, vp2 = lam * Ev[i, 0], lam * Ev[i, 1], lam * Ev[i, 2], lam * Ev[i, 3], lam * Ev[i, 4]
        um1, u0, up1 = 2.0 * lam * Ev[i, 5], 2.0 * lam * Ev[i, 6], 2.0 * lam * Ev[i, 7]
        p_2 = pad[a - 2]
        p_1 = pad[a - 1]
        p0 = pad[a]
        p1 = pad[a + 1]
        p2 = pad[a + 2]
        for j in range(w):
            c = j + 2
            hm1 = Eh[5, j]
            h0 = Eh[6, j]
            hp1 = Eh[7, j]
            e = (vm2 * p_2[c] + vm1 * p_1[c] + (v0 + lam * Eh[2, j]) * p0[c] + vp1 * p1[c]
                 + vp2 * p2[c]
                 + lam * (Eh[0, j] * p0[c - 2] + Eh[1, j] * p0[c - 1] + Eh[3, j] * p0[c + 1]
                          + Eh[4, j] * p0[c + 2])
                 + um1 * (hm1 * p_1[c - 1] + h0 * p_1[c] + hp1 * p_1[c + 1])
                 + u0 * (hm1 * p0[c - 1] + h0 * p0[c] + hp1 * p0[c + 1])
                 + up1 * (hm1 * p1[c - 1] + h0 * p1[c] + hp1 * p1[c + 1]))
            if has_s:
                e += (S[0, 0, i, j] * p_1[c - 1] + S[0, 1, i, j] * p_1[c]
                      + S[0, 2, i, j] * p_1[c + 1] + S[1, 0, i, j] * p0[c - 1]
                      + S[1, 2, i, j] * p0[c + 1] + S[2, 0, i, j] * p1[c - 1]
                      + S[2, 1, i, j] * p1[c] + S[2, 2, i, j] * p1[c + 1])
            out[i, j] = beta * b[i, j] - d[i, j] * p0[c] - e


@njit(cache=True, fastmath=True, nogil=True)
def band_update(r, dinv, l1, l2, x, omega, out):
    """out = x + ω M^{-1} r, M the column blocks factored by :func:`.thin_plate._band_setup`.

    ``M = L D L^T`` per column (``dinv = 1 / D``, shape ``(H, W)``; ``l1[i] = L[i, i - 1]``,
    ``l2[i] = L[i, i - 2]``). ``r``, ``l1`` and ``l2`` have two extra zero rows at the end
    (shape ``(H + 2, W)``), so the substitutions need no branches: rows ``-1``, ``-2``
    (wrapped) and ``H``, ``H + 1`` read zeros. ``r[:H]`` is overwritten (it holds the
    intermediate solves). Two passes: forward substitution ``L y = r``, then backward
    ``L^T z = D^{-1} y`` fused with the update.
    """
    h, w = dinv.shape
    for i in range(h):                      # forward: L y = r
        for j in range(w):
            r[i, j] -= l1[i, j] * r[i - 1, j] + l2[i, j] * r[i - 2, j]
    for i in range(h - 1, -1, -1):          # backward: L^T z = D^{-1} y, out = x + ω z
        for j in range(w):
            z = dinv[i, j] * r[i, j] - (l1[i + 1, j] * r[i + 1, j] + l2[i + 2, j] * r[i + 2, j])
            r[i, j] = z
            out[i, j] = x[i, j] + omega * z


@njit(cache=True, nogil=True)
def band_factor(diag, off1, off2, dinv, l1, l2):
    """``L D L^T`` of the pentadiagonal column blocks of :func:`.thin_plate._band_setup`, every
    column at once, in float64 (no fastmath: the twin's operations in its order, the same bits).

    ``diag`` (H, W) and ``off1`` (H - 1, W) are the blocks' diagonal and first off-diagonal,
    ``off2`` (H - 2,) the second (the same in every column); writes ``dinv = 1 / D`` (H, W) and
    ``l1[i] = L[i, i - 1]``, ``l2[i] = L[i, i - 2]`` into the zeroed ``(H + 2, W)`` arrays (any
    float dtype: rounded once, at the end).
    """
    h, w = diag.shape
    dd = np.empty((h, w))
    f1 = np.zeros((h + 2, w))
    for j in range(w):
        dd[0, j] = diag[0, j]
    if h > 1:
        for j in range(w):
            u1 = off1[0, j] / dd[0, j]
            f1[1, j] = u1
            dd[1, j] = diag[1, j] - u1 * u1 * dd[0, j]
    for i in range(2, h):
        o2 = off2[i - 2]
        for j in range(w):
            u2 = o2 / dd[i - 2, j]
            u1 = (off1[i - 1, j] - u2 * f1[i - 1, j] * dd[i - 2, j]) / dd[i - 1, j]
            dd[i, j] = diag[i, j] - u1 * u1 * dd[i - 1, j] - u2 * u2 * dd[i - 2, j]
            f1[i, j] = u1
            l2[i, j] = u2
    for i in range(h):
        for j in range(w):
            dinv[i, j] = 1.0 / dd[i, j]
    for i in range(h + 2):
        for j in range(w):
            l1[i, j] = f1[i, j]


@njit(cache=True, nogil=True)
def restrict(ra, rj, rv, ca, cj, cv, r, tmp, out):
    """``out = P_r^T r P_c`` (the residual on the coarse grid), ``P_r^T`` and ``P_c^T`` as CSR
    arrays ``(indptr, indices, data)``; ``tmp`` (coarse rows x fine columns) is work space.

    The products of scipy's CSR kernel (``P_c^T @ (P_r^T @ r).T``) in its order and in the
    arrays' precision (no fastmath): the same bits, without the transposed copies and the
    per-call overhead (issue 27: 0.15 ms per product, four per V-cycle level).
    """
    hc = ra.size - 1
    wc = ca.size - 1
    w = r.shape[1]
    for i in range(hc):
        for j in range(w):
            tmp[i, j] = 0
        for k in range(ra[i], ra[i + 1]):
            a = rv[k]
            q = rj[k]
            for j in range(w):
                tmp[i, j] += a * r[q, j]
        for jc in range(wc):
            out[i, jc] = 0
            for k in range(ca[jc], ca[jc + 1]):
                out[i, jc] += cv[k] * tmp[i, cj[k]]


@njit(cache=True, nogil=True)
def prolong_add(ra, rj, rv, ca, cj, cv, ec, tmp, row, x):
    """``x += P_r ec P_c^T`` (the coarse correction, bilinear), ``P_r`` and ``P_c`` as CSR
    arrays; ``tmp`` (coarse rows x fine columns) and ``row`` (fine columns) are work space.

    scipy's ``P_r @ (P_c @ ec.T).T`` in its order and precision: the same bits.
    """
    hc = ec.shape[0]
    h = ra.size - 1
    w = ca.size - 1
    for i in range(hc):
        for j in range(w):
            tmp[i, j] = 0
            for k in range(ca[j], ca[j + 1]):
                tmp[i, j] += cv[k] * ec[i, cj[k]]
    for i in range(h):
        for j in range(w):
            row[j] = 0
        for k in range(ra[i], ra[i + 1]):
            a = rv[k]
            q = rj[k]
            for j in range(w):
                row[j] += a * tmp[q, j]
        for j in range(w):
            x[i, j] += row[j]


@njit(cache=True, nogil=True)
def accumulate_stencil(r0, c0, fr, fc, S):
    """``S += A^T A`` of bilinear samples as a ``(3, 3, H, W)`` float64 stencil, the diagonal in
    ``S[1, 1]``: sample ``k`` couples the 2 x 2 pixels from ``(r0[k], c0[k])`` with the weights
    ``(1 - fr, fr) x (1 - fc, fc)``. The twin's ``np.bincount`` order (the 16 weight products one
    after the other, each over the samples; no fastmath): the same bits, without its index and
    weight arrays (issue 27: 4 ms per coarse grid at 512²).
    """
    _, _, h, w = S.shape
    n = r0.size
    for a in range(2):
        for b in range(2):
            for a2 in range(2):
                for b2 in range(2):
                    sa, sb = a2 - a + 1, b2 - b + 1
                    for q in range(n):
                        f_r, f_c = fr[q], fc[q]
                        wra = f_r if a == 1 else 1.0 - f_r
                        wcb = f_c if b == 1 else 1.0 - f_c
                        wra2 = f_r if a2 == 1 else 1.0 - f_r
                        wcb2 = f_c if b2 == 1 else 1.0 - f_c
                        i, j = r0[q] + a, c0[q] + b
                        S[sa, sb, i, j] += wra * wcb * wra2 * wcb2


@njit(cache=True, nogil=True)
def cg_update(x, r, r_old, p, kp, alpha, r32):
    """One conjugate-gradient step's vector updates in one pass: ``r_old = r``, ``x += α p``,
    ``r -= α kp`` and ``r32 = r`` in the V-cycle's precision (float64, no fastmath: the twin's
    numpy operations, the same bits; issue 27: six passes and three temporaries before)."""
    h, w = x.shape
    for i in range(h):
        for j in range(w):
            rv = r[i, j]
            r_old[i, j] = rv
            x[i, j] = x[i, j] + alpha * p[i, j]
            rv = rv - alpha * kp[i, j]
            r[i, j] = rv
            r32[i, j] = rv


@njit(cache=True, nogil=True)
def cg_direction(p, z, beta):
    """``p = β p + z`` in one pass (the twin's ``p *= β; p += z``, the same bits)."""
    h, w = p.shape
    for i in range(h):
        for j in range(w):
            p[i, j] = p[i, j] * beta + z[i, j]
