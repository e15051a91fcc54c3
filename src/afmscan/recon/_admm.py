"""ADMM for sampled-image reconstruction with TV and/or weighted-DCT ℓ1 penalties.

Problem (normalised heights, ``A`` selects the measured pixels, ``D`` orthonormal DCT):

    minimise over x   1/2 ||A x - b||²  +  λ_tv TV(x)  +  λ_c ||w ∘ D x||_1

Splitting ``u = x`` (data), ``d = ∇x`` (TV) and ``c = D x`` (DCT) gives an x-update
``(ρ_u I + ρ_d ∇^T∇ + ρ_c I) x = rhs`` that the DCT-II diagonalises exactly (Neumann
differences), so each iteration is one DCT, one inverse DCT and pixel-wise shrinkages,
with no inner linear solver. The u-update is a per-pixel average of the prediction and
the measurement, the d-update (isotropic or vertical) shrinkage, the c-update a soft
threshold (split Bregman / ADMM in scaled form; Goldstein & Osher 2009, Boyd et al. 2011).
"""

from __future__ import annotations

import numpy as np

from .._shared.kernels import check_backend
from ._admm_numpy import admm as admm_numpy
from ._admm_terms import MIN_ITER, _data_terms, _t_image
from .operators import dct2, gradient, idct2, laplacian_eigenvalues

#: Default ADMM penalties (ρ_u, ρ_d, ρ_c) as multiples of λ (so the shrinkage thresholds
#: λ/ρ stay fixed whatever the noise level). Chosen for the speed at which the objective
#: converges (not for image quality) at λ from 1e-3 to 2e-2; the minimiser does not depend
#: on them, only the iterations needed to reach it.
RHO_SCALE = (3.0, 10.0, 10.0)


def admm(y_idx, idx, shape, *, lam_tv, lam_dct, w, direction, rho, n_iter=200, tol=1e-4,
         dtype=np.float32, backend="numba", x0=None):
    """Run the ADMM; returns the image in normalised units (see module docstring).

    ``idx`` is either the flat indices of measured pixels (on-grid samples, ``y_idx`` their
    values) or a :class:`~afmscan.recon.offgrid.SampleOperator` (any samples, ``y_idx``
    their normalised values); off the grid the data step is linearised with the diagonal
    majoriser ``diag(A^T 1) ⪰ A^T A`` (a proximal ADMM, same minimiser). ``x0`` warm-starts
    the image. ``backend="numba"`` fuses the pixel-wise steps into three kernels
    (:mod:`afmscan.recon._admm_kernel`); ``"numpy"`` is the pure-numpy twin
    (:mod:`afmscan.recon._admm_numpy`).
    """
    if check_backend(backend) == "numba":
        return _admm_numba(y_idx, idx, shape, lam_tv=lam_tv, lam_dct=lam_dct, w=w,
                           direction=direction, rho=rho, n_iter=n_iter, tol=tol, dtype=dtype,
                           x0=x0)
    return admm_numpy(y_idx, idx, shape, lam_tv=lam_tv, lam_dct=lam_dct, w=w,
                      direction=direction, rho=rho, n_iter=n_iter, tol=tol, dtype=dtype, x0=x0)


def _admm_numba(y_idx, idx, shape, *, lam_tv, lam_dct, w, direction, rho, n_iter=200, tol=1e-4,
                dtype=np.float32, x0=None):
    """The iteration of :func:`afmscan.recon._admm_numpy.admm`, pixel-wise steps in numba kernels."""
    # numba is loaded only when the numba backend runs (the numpy twin never loads it)
    from ._admm_kernel import dct_step_kernel, post_kernel, rhs_kernel

    f = np.dtype(dtype).type
    rho_u, rho_d, rho_c = (float(r) for r in rho)
    use_tv = bool(lam_tv > 0)
    use_dct = bool(lam_dct > 0)
    ndir = 2 if direction == "both" else 1
    denom = np.full(shape, rho_u, dtype=np.float64)
    if use_tv:
        denom += rho_d * laplacian_eigenvalues(shape, direction)
    if use_dct:
        denom += rho_c
    inv_denom = (1.0 / denom).astype(dtype)
    op, dsum, t_img, x = _data_terms(y_idx, idx, shape, dtype)
    if x0 is not None:
        x = np.asarray(x0, dtype).copy()
    u = x.copy()
    p = np.zeros_like(x)
    g = gradient(x, direction)
    d0 = g[0].copy()
    d1 = g[1].copy() if ndir == 2 else np.zeros((1, 1), dtype=dtype)
    q0 = np.zeros_like(x)
    q1 = np.zeros_like(x) if ndir == 2 else np.zeros((1, 1), dtype=dtype)
    if use_dct:
        c = dct2(x).astype(dtype)
        r = np.zeros_like(c)
        thr_c = (lam_dct * w / rho_c).astype(dtype)
    else:
        c = r = thr_c = np.zeros((1, 1), dtype=dtype)
    thr_d = f(lam_tv / rho_d) if use_tv else f(0)
    rhs = np.empty_like(x)
    for it in range(int(n_iter)):
        rhs_kernel(u, p, d0, q0, d1, q1, f(rho_u), f(rho_d), use_tv, ndir, rhs)
        R = dct2(rhs)
        dct_step_kernel(R, c, r, inv_denom, thr_c, f(rho_c), use_dct)
        x_new = idct2(R)
        if op is not None:
            t_img = _t_image(op, dsum, u, y_idx, dtype)
        dx2, nx2 = post_kernel(x_new, x, u, p, dsum, t_img, d0, q0, d1, q1, f(rho_u), thr_d,
                               use_tv, ndir)
        x = x_new
        if tol > 0 and it >= MIN_ITER and nx2 > 0 and dx2 <= tol * tol * nx2:
            break
    return x
