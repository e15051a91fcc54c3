"""Numba kernels of the ADMM iteration (:mod:`afmscan.recon._admm`), one pass each.

They fuse the pixel-wise steps that the numpy twin (:mod:`afmscan.recon._admm_numpy`) does with
several array operations; ``tests/recon/test_admm_kernel.py`` checks them against it.
``direction`` is 2 for isotropic TV (``gy``, ``gx``) and 1 for vertical-only TV. The
loops are branch-free in the data (shrinkages by ``max``/``copysign``, the sampling mask
as a 0/1 array), which keeps them fast.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def rhs_kernel(u, p, d0, q0, d1, q1, rho_u, rho_d, use_tv, direction, out):
    """out = ρ_u (u + p) + ρ_d ∇^T (d + q)."""
    h, w = u.shape
    for i in range(h):
        for j in range(w):
            out[i, j] = rho_u * (u[i, j] + p[i, j])
    if not use_tv:
        return
    for i in range(h):
        up = i > 0
        down = i < h - 1
        for j in range(w):
            a = 0.0
            if down:
                a -= d0[i, j] + q0[i, j]
            if up:
                a += d0[i - 1, j] + q0[i - 1, j]
            out[i, j] += rho_d * a
    if direction == 2:
        for i in range(h):
            out[i, 0] -= rho_d * (d1[i, 0] + q1[i, 0])
            for j in range(1, w - 1):
                out[i, j] += rho_d * ((d1[i, j - 1] + q1[i, j - 1]) - (d1[i, j] + q1[i, j]))
            out[i, w - 1] += rho_d * (d1[i, w - 2] + q1[i, w - 2])


@njit(cache=True)
def dct_step_kernel(R, c, r, inv_denom, thr_c, rho_c, use_dct):
    """In place: R <- (R + ρ_c (c + r)) / denom; then the c (soft threshold) and r updates."""
    h, w = R.shape
    for i in range(h):
        for j in range(w):
            if use_dct:
                xh = (R[i, j] + rho_c * (c[i, j] + r[i, j])) * inv_denom[i, j]
                t = xh - r[i, j]
                cn = math.copysign(max(abs(t) - thr_c[i, j], 0.0), t)
                c[i, j] = cn
                r[i, j] = r[i, j] + cn - xh
                R[i, j] = xh
            else:
                R[i, j] = R[i, j] * inv_denom[i, j]


@njit(cache=True, fastmath=True, inline="always")
def _iso_shrink(gy, gx, q0, q1, thr_d):
    """Isotropic TV shrinkage of one pixel: ``(d0, q0, d1, q1)`` updated."""
    ty = gy - q0
    tx = gx - q1
    nrm = math.sqrt(ty * ty + tx * tx)
    s = max(1.0 - thr_d / max(nrm, 1e-30), 0.0)
    dy = s * ty
    dxv = s * tx
    return dy, q0 + dy - gy, dxv, q1 + dxv - gx


@njit(cache=True, fastmath=True)
def post_kernel(x, x_old, u, p, dsum, t_img, d0, q0, d1, q1, rho_u, thr_d, use_tv, direction):
    """u, p (data split) and d, q (TV split) updates; returns (||x - x_old||², ||x||²).

    The u-update is ``u = (t + ρ_u v) / (dsum + ρ_u)`` with ``v = x - p``: ``dsum`` is
    ``A^T 1`` (1 at measured pixels and 0 elsewhere on the grid) and ``t`` is
    ``dsum ∘ u - A^T (A u - b)`` (on the grid: the measurements on their pixels), i.e. the
    exact data prox on the grid and its diagonally majorised (linearised) form off it.
    fastmath only lets the two sums be reassociated (vectorised); all values are finite.
    """
    h, w = x.shape
    dx2 = 0.0
    nx2 = 0.0
    for i in range(h):
        for j in range(w):
            xv = x[i, j]
            e = xv - x_old[i, j]
            dx2 += e * e
            nx2 += xv * xv
            uv = (t_img[i, j] + rho_u * (xv - p[i, j])) / (dsum[i, j] + rho_u)
            u[i, j] = uv
            p[i, j] = p[i, j] + uv - xv
    if not use_tv:
        return dx2, nx2
    for i in range(h):
        last_row = i == h - 1
        if direction == 2:
            # the last column peeled off (no branch in the loop: 15 % faster at 512², issue 27);
            # the differences in float64 as before (``0.0 if ... else`` made them float64)
            xi = x[i]
            xn = x[i] if last_row else x[i + 1]
            for j in range(w - 1):
                xv = xi[j]
                gy = 0.0 if last_row else xn[j] - xv
                gx = np.float64(xi[j + 1] - xv)
                d0[i, j], q0[i, j], d1[i, j], q1[i, j] = _iso_shrink(gy, gx, q0[i, j], q1[i, j], thr_d)
            j = w - 1
            gy = 0.0 if last_row else xn[j] - xi[j]
            d0[i, j], q0[i, j], d1[i, j], q1[i, j] = _iso_shrink(gy, 0.0, q0[i, j], q1[i, j], thr_d)
        else:
            for j in range(w):
                xv = x[i, j]
                gy = 0.0 if last_row else x[i + 1, j] - xv
                ty = gy - q0[i, j]
                dy = math.copysign(max(abs(ty) - thr_d, 0.0), ty)
                d0[i, j] = dy
                q0[i, j] = q0[i, j] + dy - gy
    return dx2, nx2
