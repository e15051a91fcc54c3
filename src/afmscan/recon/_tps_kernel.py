"""Numba kernels of the thin-plate conjugate-gradient solver (:mod:`afmscan.recon.thin_plate`).

Twin: :mod:`afmscan.recon._tps_numpy` (same names, pure numpy);
``tests/recon/test_tps_kernel.py`` compares them. ``fastmath`` only lets sums be reassociated
(vectorised); every value is finite.

The operator of one multigrid level is ``K x = d ∘ x + S ⋆ x + λ E x``: ``d`` the diagonal of
the data term ``A^T A``, ``S`` its off-diagonal part as a 3 x 3 stencil per pixel (shape
``(3, 3, H, W)``, ``S[a, b, i, j]`` couples pixel ``(i, j)`` with ``(i + a - 1, j + b - 1)``,
zero where that neighbour is off the grid; an empty ``(3, 3, 0, 0)`` array when the samples
are at pixel centres and ``A^T A`` is diagonal) and ``E`` the bending energy's operator.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, fastmath=True)
def reflect_pad(x, pad):
    """pad[2:-2, 2:-2] = x, two ghost cells on each side by half-sample reflection.

    ``pad`` has shape ``(H + 4, W + 4)``; ghost ``-1`` is pixel ``0`` and ghost ``-2`` is
    pixel ``1`` (the Neumann extension: the 5-point Laplacian of the padded image is
    itself reflection-symmetric, so the 13-point stencil of ``Δ²`` on it is ``Δ_N² x``).
    """
    h, w = x.shape
    j1 = 1 if w > 1 else 0
    i1 = 1 if h > 1 else 0
    for i in range(h):
        for j in range(w):
            pad[i + 2, j + 2] = x[i, j]
        pad[i + 2, 1] = x[i, 0]
        pad[i + 2, 0] = x[i, j1]
        pad[i + 2, w + 2] = x[i, w - 1]
        pad[i + 2, w + 3] = x[i, w - 1 - j1]
    for j in range(w + 4):
        pad[1, j] = pad[2, j]
        pad[0, j] = pad[2 + i1, j]
        pad[h + 2, j] = pad[h + 1, j]
        pad[h + 3, j] = pad[h + 1 - i1, j]


@njit(cache=True, fastmath=True)
def _s_at(pad, S, i, j):
    """(S ⋆ x)[i, j], x read from its padded copy (S is zero towards off-grid neighbours)."""
    a = i + 2
    b = j + 2
    return (S[0, 0, i, j] * pad[a - 1, b - 1] + S[0, 1, i, j] * pad[a - 1, b]
            + S[0, 2, i, j] * pad[a - 1, b + 1] + S[1, 0, i, j] * pad[a, b - 1]
            + S[1, 2, i, j] * pad[a, b + 1] + S[2, 0, i, j] * pad[a + 1, b - 1]
            + S[2, 1, i, j] * pad[a + 1, b] + S[2, 2, i, j] * pad[a + 1, b + 1])


@njit(cache=True, fastmath=True)
def _stencil_add(pad, S, out):
    """out += S ⋆ x (x in ``pad``)."""
    h, w = out.shape
    for i in range(h):
        for j in range(w):
            out[i, j] += _s_at(pad, S, i, j)


@njit(cache=True, fastmath=True)
def _lap2_at(pad, i, j):
    """(Δ_N² x)[i, j]: the 13-point stencil on the reflect-padded x."""
    a = i + 2
    b = j + 2
    return (20.0 * pad[a, b]
            - 8.0 * (pad[a - 1, b] + pad[a + 1, b] + pad[a, b - 1] + pad[a, b + 1])
            + 2.0 * (pad[a - 1, b - 1] + pad[a - 1, b + 1] + pad[a + 1, b - 1] + pad[a + 1, b + 1])
            + pad[a - 2, b] + pad[a + 2, b] + pad[a, b - 2] + pad[a, b + 2])


@njit(cache=True, fastmath=True)
def laplacian_apply(x, d, S, lam, pad, out):
    """out = d ∘ x + S ⋆ x + λ Δ_N² x, ``Δ_N = ∇^T ∇`` the Neumann Laplacian.

    ``pad``: work array of shape ``(H + 4, W + 4)``; ``S``: see the module docstring.
    """
    h, w = x.shape
    reflect_pad(x, pad)
    if S.shape[2] == h:
        for i in range(h):
            for j in range(w):
                out[i, j] = d[i, j] * x[i, j] + lam * _lap2_at(pad, i, j) + _s_at(pad, S, i, j)
    else:
        for i in range(h):
            for j in range(w):
                out[i, j] = d[i, j] * x[i, j] + lam * _lap2_at(pad, i, j)


@njit(cache=True, fastmath=True)
def laplacian_residual(x, d, S, lam, pad, b, out):
    """out = b - K x, K as in :func:`laplacian_apply` (one fused pass)."""
    h, w = x.shape
    reflect_pad(x, pad)
    if S.shape[2] == h:
        for i in range(h):
            for j in range(w):
                out[i, j] = b[i, j] - (d[i, j] * x[i, j] + lam * _lap2_at(pad, i, j)
                                       + _s_at(pad, S, i, j))
    else:
        for i in range(h):
            for j in range(w):
                out[i, j] = b[i, j] - (d[i, j] * x[i, j] + lam * _lap2_at(pad, i, j))


@njit(cache=True, fastmath=True)
def thin_plate_apply(x, d, S, lam, pad, out):
    """out = d ∘ x + S ⋆ x + λ T x, T the thin-plate operator (see :mod:`.thin_plate`).

    ``T = D_rr^T D_rr + 2 D_rc^T D_rc + D_cc^T D_cc`` with the second differences taken
    only where they are defined (so planes are its null space). ``pad``: work array of
    shape ``(H + 4, W + 4)``, used for the zero-padded differences and ``S``'s neighbours.
    """
    h, w = x.shape
    for j in range(1, w + 1):        # second differences down the columns (rows 2..h-1)
        pad[0, j] = 0.0
        pad[1, j] = 0.0
        pad[h, j] = 0.0
        pad[h + 1, j] = 0.0
    for i in range(1, h - 1):
        for j in range(w):
            pad[i + 1, j + 1] = x[i - 1, j] - 2.0 * x[i, j] + x[i + 1, j]
    for i in range(h):
        for j in range(w):
            out[i, j] = d[i, j] * x[i, j] + lam * (pad[i, j + 1] - 2.0 * pad[i + 1, j + 1]
                                                   + pad[i + 2, j + 1])
    for i in range(1, h + 1):        # along the rows (columns 2..w-1)
        pad[i, 0] = 0.0
        pad[i, 1] = 0.0
        pad[i, w] = 0.0
        pad[i, w + 1] = 0.0
    for i in range(h):
        for j in range(1, w - 1):
            pad[i + 1, j + 1] = x[i, j - 1] - 2.0 * x[i, j] + x[i, j + 1]
    for i in range(h):
        for j in range(w):
            out[i, j] += lam * (pad[i + 1, j] - 2.0 * pad[i + 1, j + 1] + pad[i + 1, j + 2])
    for j in range(w + 1):           # mixed (rows 1..h-1, columns 1..w-1)
        pad[0, j] = 0.0
        pad[h, j] = 0.0
    for i in range(h + 1):
        pad[i, 0] = 0.0
        pad[i, w] = 0.0
    for i in range(h - 1):
        for j in range(w - 1):
            pad[i + 1, j + 1] = x[i, j] - x[i, j + 1] - x[i + 1, j] + x[i + 1, j + 1]
    for i in range(h):
        for j in range(w):
            out[i, j] += 2.0 * lam * (pad[i + 1, j + 1] - pad[i + 1, j] - pad[i, j + 1]
                                      + pad[i, j])
    if S.shape[2] == h:
        reflect_pad(x, pad)
        _stencil_add(pad, S, out)


@njit(cache=True, fastmath=True)
def thin_plate_residual(x, d, S, lam, pad, b, out):
    """out = b - K x, K as in :func:`thin_plate_apply`."""
    thin_plate_apply(x, d, S, lam, pad, out)
    h, w = x.shape
    for i in range(h):
        for j in range(w):
            out[i, j] = b[i, j] - out[i, j]


@njit(cache=True, fastmath=True)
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


@njit(cache=True, fastmath=True)
def cg_direction(p, z, beta):
    """p = z + β p (in place)."""
    h, w = p.shape
    for i in range(h):
        for j in range(w):
            p[i, j] = z[i, j] + beta * p[i, j]


@njit(cache=True, fastmath=True)
def dot(a, b):
    """Σ a ∘ b with a float64 accumulator."""
    h, w = a.shape
    s = 0.0
    for i in range(h):
        for j in range(w):
            s += a[i, j] * b[i, j]
    return s


@njit(cache=True, fastmath=True)
def prolong_add(xc, i0r, i1r, fr, i0c, i1c, fc, tmp, out):
    """out += P xc: bilinear interpolation of the coarse image at the fine pixels.

    Fine row ``i`` reads coarse rows ``i0r[i]``, ``i1r[i]`` with weights ``1 - fr[i]``,
    ``fr[i]`` (columns likewise). Separable: along the rows into ``tmp`` (shape
    ``(hc, W)``), then down the columns.
    """
    hc, wc = xc.shape
    h, w = out.shape
    for i in range(hc):
        for j in range(w):
            g = fc[j]
            tmp[i, j] = (1.0 - g) * xc[i, i0c[j]] + g * xc[i, i1c[j]]
    for i in range(h):
        a0 = i0r[i]
        a1 = i1r[i]
        g = fr[i]
        for j in range(w):
            out[i, j] += (1.0 - g) * tmp[a0, j] + g * tmp[a1, j]


@njit(cache=True, fastmath=True)
def restrict(r, i0r, i1r, fr, i0c, i1c, fc, tmp, outc):
    """outc = P^T r (the exact adjoint of :func:`prolong_add`), rows then columns.

    ``tmp``: work array of shape ``(hc, W)``.
    """
    hc, wc = outc.shape
    h, w = r.shape
    for i in range(hc):
        for j in range(w):
            tmp[i, j] = 0.0
    for i in range(h):
        a0 = i0r[i]
        a1 = i1r[i]
        g1 = fr[i]
        g0 = 1.0 - g1
        for j in range(w):
            v = r[i, j]
            tmp[a0, j] += g0 * v
            tmp[a1, j] += g1 * v
    for i in range(hc):
        for j in range(wc):
            outc[i, j] = 0.0
        for j in range(w):
            v = tmp[i, j]
            g1 = fc[j]
            outc[i, i0c[j]] += (1.0 - g1) * v
            outc[i, i1c[j]] += g1 * v


@njit(cache=True, fastmath=True)
def band_setup(d, s_down, lam, av0, av1, av2, bv0, bv1, ah0, bh0, dinv, l1, l2):
    """Build and factor (``L D L^T``) the pentadiagonal column blocks of K, all columns at once.

    Column ``j``'s block: diagonal ``d[i, j] + λ (av0[i] + 2 bv0[i] bh0[j] + ah0[j])``, first
    off-diagonal (rows ``i``, ``i + 1``) ``s_down[i, j] + λ (av1[i] + 2 bv1[i] bh0[j])`` and
    second ``λ av2[i]``: the vertical couplings of ``d ∘ x + S ⋆ x + λ E x`` with
    ``E = A ⊗ I + 2 B ⊗ B + I ⊗ A`` (``av*``, ``bv*`` the bands of ``A``, ``B`` down a
    column, ``ah0``, ``bh0`` their diagonals along a row; ``s_down = S[2, 1]`` or an empty
    ``(0, 0)`` array). Writes ``dinv = 1 / D`` and the unit lower factor's sub-diagonals
    ``l1[i] = L[i, i - 1]``, ``l2[i] = L[i, i - 2]`` (zero where undefined); the recurrence
    runs in float64 whatever the output type.
    """
    h, w = d.shape
    has_s = s_down.shape[0] == h
    dm1 = np.zeros(w)                   # D of row i - 1
    dm2 = np.zeros(w)                   # D of row i - 2
    lm1 = np.zeros(w)                   # L[i - 1, i - 2]
    for i in range(h):
        for j in range(w):
            a0 = d[i, j] + lam * (av0[i] + 2.0 * bv0[i] * bh0[j] + ah0[j])
            u1 = 0.0
            u2 = 0.0
            if i >= 2:
                u2 = lam * av2[i - 2] / dm2[j]
            if i >= 1:
                c = lam * (av1[i - 1] + 2.0 * bv1[i - 1] * bh0[j])
                if has_s:
                    c += s_down[i - 1, j]
                c -= u2 * lm1[j] * dm2[j]
                u1 = c / dm1[j]
            dd = a0 - u1 * u1 * dm1[j] - u2 * u2 * dm2[j]
            dinv[i, j] = 1.0 / dd
            l1[i, j] = u1
            l2[i, j] = u2
            dm2[j] = dm1[j]
            dm1[j] = dd
            lm1[j] = u1


@njit(cache=True, fastmath=True)
def band_update(r, dinv, l1, l2, x, omega, out):
    """out = x + ω M^{-1} r, M the column blocks factored by :func:`band_setup`.

    ``r`` is overwritten (it holds the intermediate solves). Two passes: forward
    substitution ``L y = r``, then backward ``L^T z = D^{-1} y`` fused with the update.
    """
    h, w = r.shape
    for i in range(1, h):                   # forward: L y = r
        if i >= 2:
            for j in range(w):
                r[i, j] -= l1[i, j] * r[i - 1, j] + l2[i, j] * r[i - 2, j]
        else:
            for j in range(w):
                r[i, j] -= l1[i, j] * r[i - 1, j]
    for i in range(h - 1, -1, -1):          # backward: L^T z = D^{-1} y, out = x + ω z
        if i <= h - 3:
            for j in range(w):
                z = dinv[i, j] * r[i, j] - (l1[i + 1, j] * r[i + 1, j] + l2[i + 2, j] * r[i + 2, j])
                r[i, j] = z
                out[i, j] = x[i, j] + omega * z
        elif i == h - 2:
            for j in range(w):
                z = dinv[i, j] * r[i, j] - l1[i + 1, j] * r[i + 1, j]
                r[i, j] = z
                out[i, j] = x[i, j] + omega * z
        else:
            for j in range(w):
                z = dinv[i, j] * r[i, j]
                r[i, j] = z
                out[i, j] = x[i, j] + omega * z


@njit(cache=True)
def accumulate_stencil(r0, c0, fr, fc, d, S):
    """Add ``w w^T`` of every bilinear sample to the data term ``(d, S)`` (in place).

    Sample ``k`` has weights ``(1 - fr) (1 - fc)``, ``(1 - fr) fc``, ``fr (1 - fc)``,
    ``fr fc`` on pixels ``(r0, c0)``, ``(r0, c0 + 1)``, ``(r0 + 1, c0)``, ``(r0 + 1, c0 + 1)``;
    ``d`` gets the squares, ``S`` the couplings (see the module docstring).
    """
    for k in range(r0.size):
        i = r0[k]
        j = c0[k]
        wr0 = 1.0 - fr[k]
        wr1 = fr[k]
        wc0 = 1.0 - fc[k]
        wc1 = fc[k]
        for a in range(2):
            wa = wr0 if a == 0 else wr1
            for b in range(2):
                wab = wa * (wc0 if b == 0 else wc1)
                for a2 in range(2):
                    wa2 = wr0 if a2 == 0 else wr1
                    for b2 in range(2):
                        v = wab * wa2 * (wc0 if b2 == 0 else wc1)
                        if a == a2 and b == b2:
                            d[i + a, j + b] += v
                        else:
                            S[a2 - a + 1, b2 - b + 1, i + a, j + b] += v
