"""Numba kernels of the thin-plate conjugate-gradient solver (:mod:`afmscan.recon.thin_plate`).

Twin: :mod:`afmscan.recon._tps_numpy` (same names, pure numpy); ``tests/test_recon_kernels.py``
compares them. ``fastmath`` only lets sums be reassociated (vectorised); every value is
finite.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, fastmath=True)
def normal_apply(x, d, lam, tmp, out):
    """out = d ∘ x + λ T x, T the thin-plate operator (see :mod:`afmscan.recon.thin_plate`).

    ``T = D_rr^T D_rr + 2 D_rc^T D_rc + D_cc^T D_cc`` with the second differences taken
    only where they are defined (so planes are its null space). ``tmp`` is a work array of
    shape ``(3, H + 2, W + 2)`` (the three differences, zero-padded: branch-free loops).
    """
    h, w = x.shape
    r = tmp[0]
    c = tmp[1]
    m = tmp[2]
    for i in range(h + 2):                  # zero what the loops below leave unset
        for j in (0, 1, w, w + 1):
            r[i, j] = 0.0
            c[i, j] = 0.0
            m[i, j] = 0.0
    for j in range(w + 2):
        for i in (0, 1, h, h + 1):
            r[i, j] = 0.0
            c[i, j] = 0.0
            m[i, j] = 0.0
    for i in range(1, h - 1):
        for j in range(w):
            r[i + 1, j + 1] = x[i - 1, j] - 2.0 * x[i, j] + x[i + 1, j]
    for i in range(h):
        for j in range(1, w - 1):
            c[i + 1, j + 1] = x[i, j - 1] - 2.0 * x[i, j] + x[i, j + 1]
    for i in range(h - 1):
        for j in range(w - 1):
            m[i + 1, j + 1] = x[i, j] - x[i, j + 1] - x[i + 1, j] + x[i + 1, j + 1]
    for i in range(h):
        for j in range(w):
            t = (r[i, j + 1] - 2.0 * r[i + 1, j + 1] + r[i + 2, j + 1]
                 + c[i + 1, j] - 2.0 * c[i + 1, j + 1] + c[i + 1, j + 2]
                 + 2.0 * (m[i + 1, j + 1] - m[i + 1, j] - m[i, j + 1] + m[i, j]))
            out[i, j] = d[i, j] * x[i, j] + lam * t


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
def jacobi_update(x, b, kx, inv_diag, omega):
    """x += ω inv_diag ∘ (b - kx) (in place)."""
    h, w = x.shape
    for i in range(h):
        for j in range(w):
            x[i, j] += omega * inv_diag[i, j] * (b[i, j] - kx[i, j])


@njit(cache=True, fastmath=True)
def prolong_add(xc, i0r, i1r, fr, i0c, i1c, fc, out):
    """out += P xc: bilinear interpolation of the coarse image at the fine pixels.

    Fine row ``i`` reads coarse rows ``i0r[i]``, ``i1r[i]`` with weights ``1 - fr[i]``,
    ``fr[i]`` (columns likewise).
    """
    h, w = out.shape
    for i in range(h):
        a0 = i0r[i]
        a1 = i1r[i]
        gr = fr[i]
        for j in range(w):
            b0 = i0c[j]
            b1 = i1c[j]
            gc = fc[j]
            top = xc[a0, b0] + gc * (xc[a0, b1] - xc[a0, b0])
            bot = xc[a1, b0] + gc * (xc[a1, b1] - xc[a1, b0])
            out[i, j] += top + gr * (bot - top)


@njit(cache=True, fastmath=True)
def restrict(r, i0r, i1r, fr, i0c, i1c, fc, outc):
    """outc = P^T r (the exact adjoint of :func:`prolong_add`)."""
    hc, wc = outc.shape
    for i in range(hc):
        for j in range(wc):
            outc[i, j] = 0.0
    h, w = r.shape
    for i in range(h):
        a0 = i0r[i]
        a1 = i1r[i]
        gr = fr[i]
        for j in range(w):
            b0 = i0c[j]
            b1 = i1c[j]
            gc = fc[j]
            v = r[i, j]
            outc[a0, b0] += (1.0 - gr) * (1.0 - gc) * v
            outc[a0, b1] += (1.0 - gr) * gc * v
            outc[a1, b0] += gr * (1.0 - gc) * v
            outc[a1, b1] += gr * gc * v


@njit(cache=True, fastmath=True)
def _lap_at(x, i, j, h, w):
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
    return a


@njit(cache=True, fastmath=True)
def _laplacian(x, out):
    """out = Δx (Neumann ∇^T∇): interior in a branch-free loop, then the border ring."""
    h, w = x.shape
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            out[i, j] = 4.0 * x[i, j] - x[i - 1, j] - x[i + 1, j] - x[i, j - 1] - x[i, j + 1]
    for i in range(h):
        if i == 0 or i == h - 1:
            for j in range(w):
                out[i, j] = _lap_at(x, i, j, h, w)
        else:
            out[i, 0] = _lap_at(x, i, 0, h, w)
            out[i, w - 1] = _lap_at(x, i, w - 1, h, w)


@njit(cache=True, fastmath=True)
def laplacian_apply(x, d, lam, tmp, out):
    """out = d ∘ x + λ Δ(Δx), Δ the Neumann Laplacian; ``tmp`` as for :func:`normal_apply`."""
    h, w = x.shape
    t = tmp[0, :h, :w]
    _laplacian(x, t)
    _laplacian(t, out)
    for i in range(h):
        for j in range(w):
            out[i, j] = d[i, j] * x[i, j] + lam * out[i, j]
