"""Plain-numpy twin of the ADMM's numba kernels (:mod:`afmscan.recon._admm_kernel`).

The same iteration as :func:`afmscan.recon._admm.admm` with ``backend="numba"``, written
with whole-array numpy operations; ``tests/recon/test_admm_kernel.py`` checks they agree.
"""

from __future__ import annotations

import numpy as np

from ._admm_terms import MIN_ITER, _data_terms, _t_image
from .operators import dct2, gradient, gradient_adjoint, idct2, laplacian_eigenvalues

__all__ = ["admm"]


def _shrink_iso(ty, tx, thr, dy, dx):
    """Isotropic (group) shrinkage of (ty, tx) by ``thr`` into (dy, dx)."""
    nrm = np.sqrt(ty * ty + tx * tx)
    np.maximum(nrm, 1e-30, out=nrm)
    s = 1.0 - thr / nrm
    np.maximum(s, 0.0, out=s)
    np.multiply(s, ty, out=dy)
    np.multiply(s, tx, out=dx)


def admm(y_idx, idx, shape, *, lam_tv, lam_dct, w, direction, rho, n_iter=200, tol=1e-4,
               dtype=np.float32, x0=None):
    """The ADMM of :func:`afmscan.recon._admm.admm` with numpy array operations only."""
    rho_u, rho_d, rho_c = (float(r) for r in rho)
    use_tv = lam_tv > 0
    use_dct = lam_dct > 0
    denom = np.full(shape, rho_u, dtype=dtype)
    if use_tv:
        denom += rho_d * laplacian_eigenvalues(shape, direction, dtype)
    if use_dct:
        denom += rho_c
    op, dsum, t_img, x = _data_terms(y_idx, idx, shape, dtype)
    if x0 is not None:
        x = np.asarray(x0, dtype).copy()
    u = x.copy()
    p = np.zeros_like(x)
    if use_tv:
        d = [gi.copy() for gi in gradient(x, direction)]
        q = [np.zeros_like(x) for _ in d]
        thr_d = dtype(lam_tv / rho_d)
        tmp = [np.empty_like(x) for _ in d]
        div = np.empty_like(x)
    if use_dct:
        c = dct2(x)
        r = np.zeros_like(c)
        thr_c = (lam_dct * w / rho_c).astype(dtype)
    rhs = np.empty_like(x)
    for it in range(int(n_iter)):
        np.add(u, p, out=rhs)
        rhs *= rho_u
        if use_tv:
            for di, qi, ti in zip(d, q, tmp):
                np.add(di, qi, out=ti)
            gradient_adjoint(tmp, out=div)
            div *= rho_d
            rhs += div
        R = dct2(rhs)
        if use_dct:
            R += rho_c * (c + r)
        R /= denom
        x_new = idct2(R)
        # data: u = argmin 1/2 |A u - b|² + ρ_u/2 |u - (x - p)|² (exact on the grid,
        # linearised with the diagonal majoriser off it)
        if op is not None:
            t_img = _t_image(op, dsum, u, y_idx, dtype)
        u = ((t_img + rho_u * (x_new - p)) / (dsum + rho_u)).astype(dtype)
        p += u
        p -= x_new
        if use_tv:
            g = gradient(x_new, direction)
            for gi, qi, ti in zip(g, q, tmp):
                np.subtract(gi, qi, out=ti)
            if len(g) == 2:
                _shrink_iso(tmp[0], tmp[1], thr_d, d[0], d[1])
            else:
                np.abs(tmp[0], out=d[0])
                d[0] -= thr_d
                np.maximum(d[0], 0.0, out=d[0])
                np.copysign(d[0], tmp[0], out=d[0])
            for gi, qi, di in zip(g, q, d):
                qi += di
                qi -= gi
        if use_dct:
            t = R - r
            c = np.abs(t)
            c -= thr_c
            np.maximum(c, 0.0, out=c)
            np.copysign(c, t, out=c)
            r += c
            r -= R
        if tol > 0 and it >= MIN_ITER:
            nx = float(np.linalg.norm(x_new))
            done = nx > 0 and float(np.linalg.norm(x_new - x)) <= tol * nx
        else:
            done = False
        x = x_new
        if done:
            break
    return x
