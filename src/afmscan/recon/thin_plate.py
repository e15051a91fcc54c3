"""Thin-plate (biharmonic) reconstruction by preconditioned conjugate gradients.

The smooth prior: minimise over the image ``x``

    1/2 || A x - b ||²  +  λ/2 || Δ x ||²

with ``A`` the sampling operator (bilinear for off-grid samples, :mod:`.offgrid`) and
``Δ = ∇^T ∇`` the Neumann Laplacian. As ``λ -> 0`` this is biharmonic inpainting (the
minimum-curvature surface through the samples, what ``skimage.restoration.inpaint_biharmonic``
computes with its own boundary rule); ``λ > 0`` also smooths noisy samples (a smoothing
thin-plate spline on the grid).

The normal equations ``(A^T A + λ Δ²) x = A^T b`` are solved by conjugate gradients
preconditioned by ``(d̄ I + λ Δ²)^{-1}``, which the DCT-II diagonalises (``d̄`` the mean
sample weight per pixel): one DCT pair per iteration. The preconditioner matches the
operator at high frequencies and in densely sampled regions; the slow modes are the smooth
fills of large gaps, so the solve runs coarse to fine (samples mapped onto grids of 1/2,
1/4, ... the size, each solution interpolated up as the next one's start), which removes
them at a fraction of the cost.
"""

from __future__ import annotations

import numpy as np

from .offgrid import sample_operator
from .operators import dct2, idct2, laplacian_eigenvalues

__all__ = ["thin_plate", "SMOOTHING", "COARSEST_PX"]

#: Default λ relative to the mean sample weight per pixel, ``λ = SMOOTHING · d̄``: the
#: spline's cut-off period ``2π (λ/d̄)^{1/4}`` is then about 3.5 px, below the sample spacing
#: at 10-15 % (an interpolating spline at these densities; 1e-3 and 1e-2 give the same images
#: within 0.1 dB once converged but need 4-10x the iterations).
SMOOTHING = 0.1

#: The coarse-to-fine cascade stops halving at this many pixels on the shorter side.
COARSEST_PX = 24

PRECOND_SCALE = 1.0
COARSE_ITER_FACTOR = 1


def _kernels(backend):
    if backend == "numba":
        from . import _tps_kernel as k
    elif backend == "numpy":
        from . import _tps_numpy as k
    else:
        raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
    return k


def _prolong(xc, shape):
    """Bilinear interpolation of a coarse image to the fine pixel centres ((i - 1/2) / 2)."""
    out = xc
    for axis, n in ((0, shape[0]), (1, shape[1])):
        m = out.shape[axis]
        p = (np.arange(n) - 0.5) / 2.0
        p0 = np.clip(np.floor(p).astype(np.int64), 0, m - 1)
        p1 = np.clip(p0 + 1, 0, m - 1)
        f = np.clip(p - np.floor(p), 0, 1).astype(out.dtype)
        f[p < 0] = 0
        a, b = np.take(out, p0, axis=axis), np.take(out, p1, axis=axis)
        f = f[:, None] if axis == 0 else f[None, :]
        out = a + f * (b - a)
    return out


def _cg(op, b, lam, x0, n_iter, tol, dtype, k):
    """PCG on (A^T A + λ Δ²) x = A^T b from x0; returns (x, iterations)."""
    shape = op.shape
    on_grid = op.on_grid
    dsum = op.column_sums().astype(dtype)
    d = dsum if on_grid else np.zeros(shape, dtype)
    dbar = max(float(dsum.mean()), 1e-12) * PRECOND_SCALE
    pinv = (1.0 / (dbar + lam * laplacian_eigenvalues(shape) ** 2)).astype(dtype)
    lam_f = dtype(lam)
    tmp = np.empty(shape, dtype)
    kp = np.empty(shape, dtype)

    def apply(v, out):
        k.normal_apply(v, d, lam_f, tmp, out)
        if not on_grid:
            out += op.adjoint(op.forward(v)).astype(dtype)
        return out

    atb = op.adjoint(b).astype(dtype)
    x = np.zeros(shape, dtype) if x0 is None else np.ascontiguousarray(x0, dtype)
    r = atb - apply(x, kp)
    bn2 = k.dot(atb, atb)
    if bn2 == 0:
        return np.zeros(shape, dtype), 0
    thr = tol * tol * bn2
    rr = k.dot(r, r)
    it = 0
    if rr <= thr:
        return x, 0
    z = idct2(dct2(r) * pinv).astype(dtype)
    p = z.copy()
    rz = k.dot(r, z)
    for it in range(1, int(n_iter) + 1):
        apply(p, kp)
        pkp = k.dot(p, kp)
        if not pkp > 0:
            break
        alpha = dtype(rz / pkp)
        rr = k.cg_update(x, r, p, kp, alpha)
        if rr <= thr:
            break
        z = idct2(dct2(r) * pinv).astype(dtype)
        rz_new = k.dot(r, z)
        k.cg_direction(p, z, dtype(rz_new / rz))
        rz = rz_new
    return x, it


def _solve(op, b, smoothing, n_iter, tol, dtype, backend, x0=None, levels=None):
    """Coarse-to-fine PCG; ``op`` carries positions, ``b`` the (normalised) values."""
    k = _kernels(backend)
    h, w = op.shape
    dbar = op.n / (h * w)          # mean weight per pixel (rows of A sum to 1)
    lam = smoothing * dbar
    if levels is None:
        levels = 0
        hh, ww = h, w
        while min(hh, ww) >= 2 * COARSEST_PX and x0 is None:
            hh, ww = (hh + 1) // 2, (ww + 1) // 2
            levels += 1
    if levels > 0 and x0 is None:
        hc, wc = (h + 1) // 2, (w + 1) // 2
        rc = np.clip((op.rows - 0.5) / 2.0, -0.5, hc - 0.5 - 1e-9)
        cc = np.clip((op.cols - 0.5) / 2.0, -0.5, wc - 0.5 - 1e-9)
        opc = sample_operator(b, rc, cc, (hc, wc), "bilinear")
        # Galerkin scaling: for a smooth image P x_c, Σ_fine (Δ_f P x_c)² ≈ Σ_coarse (Δ_c x_c)² / 4
        # (Δ scales with the squared pixel size, the sum with the pixel count) and the data
        # term is the same samples', so λ_c = λ / 4; with d̄_c = 4 d̄, smoothing_c = smoothing / 16
        xc, _ = _solve(opc, opc.values, smoothing / 16.0, n_iter * COARSE_ITER_FACTOR, tol, dtype,
                       backend, levels=levels - 1)
        x0 = _prolong(xc, (h, w))
    x, it = _cg(op, np.asarray(b, np.float64), lam, x0, n_iter, tol, dtype, k)
    return x, it


def _check(smoothing, n_iter, tol):
    if not (smoothing > 0) or not np.isfinite(smoothing):
        raise ValueError(f"smoothing must be a positive number, got {smoothing!r}")
    if int(n_iter) != n_iter or n_iter < 1:
        raise ValueError(f"n_iter must be a positive integer, got {n_iter!r}")
    if not (tol >= 0):
        raise ValueError(f"tol must be >= 0, got {tol!r}")


def thin_plate(values, rows, cols, shape, *, smoothing=SMOOTHING, operator="bilinear", n_iter=60,
               tol=1e-5, dtype=np.float32, backend="numba"):
    """Reconstruct an image as a thin-plate (biharmonic) surface through the samples.

    Solves ``min_x 1/2 ||A x - b||² + λ/2 ||Δx||²`` (Neumann Laplacian ``Δ``) by
    DCT-preconditioned conjugate gradients, coarse to fine. A fast replacement for
    ``skimage.restoration.inpaint_biharmonic`` that also takes off-grid samples.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights in metres.
    rows, cols : array_like, shape (n,)
        Where they were measured, in pixel units (fractional allowed; see
        :func:`afmscan.recon.offgrid.sample_operator`).
    shape : tuple of int
        ``(rows, cols)`` of the output image.
    smoothing : float
        ``λ`` relative to the mean sample weight per pixel ``d̄ = n / (H W)``:
        ``λ = smoothing · d̄`` (dimensionless; the spline's cut-off period is
        ``2π smoothing^{1/4}`` px). Default ``SMOOTHING`` = 0.1 (3.5 px).
    operator : {"bilinear", "nearest"}
        Forward operator: bilinear interpolation at the measured positions (default) or
        rounding to the nearest pixel.
    n_iter : int
        Conjugate-gradient iterations per level at most (default 60).
    tol : float
        Stop a level when ``||r|| <= tol ||A^T b||`` (default 1e-5).
    dtype : numpy dtype
        Working precision (default float32, heights scaled to unit range first).
    backend : {"numba", "numpy"}
        Kernels (:mod:`._tps_kernel`) or their pure-numpy twin.

    Returns
    -------
    ndarray of float64, shape ``shape``
        Heights in metres. A complete raster at pixel centres is returned as measured.

    References
    ----------
    .. [1] S. B. Damelin and N. S. Hoang, "On surface completion and image inpainting by
       biharmonic functions: numerical aspects", Int. J. Math. Math. Sci., 2018.
    .. [2] G. Wahba, "Spline models for observational data", SIAM, 1990 (smoothing splines).
    """
    _check(smoothing, n_iter, tol)
    op = sample_operator(values, rows, cols, shape, operator)
    return _fit(op, smoothing=smoothing, n_iter=n_iter, tol=tol, dtype=dtype, backend=backend)


def _fit(op, *, smoothing=SMOOTHING, n_iter=60, tol=1e-5, dtype=np.float32, backend="numba",
         x0=None):
    """:func:`thin_plate` on a built operator (metres in and out); ``x0`` in metres."""
    if op.is_complete:
        return op.image()
    offset = float(np.mean(op.values))
    rng = float(np.ptp(op.values))
    scale = rng if rng > 0 else 1.0
    b = (op.values - offset) / scale
    x0n = None if x0 is None else (np.asarray(x0, np.float64) - offset) / scale
    x, _ = _solve(op, b, float(smoothing), int(n_iter), float(tol), np.dtype(dtype).type, backend,
                  x0=x0n)
    return x.astype(np.float64) * scale + offset
