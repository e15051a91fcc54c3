"""Basis pursuit denoising in the 2-D DCT domain, solved by FISTA with continuation.

The AFM compressed-sensing standard (Andersson & Pao 2012; Luo, Braker, Pao & Andersson):
the image is ``x = D^T c`` with ``D`` the orthonormal 2-D DCT and ``c`` sparse, and

    minimise over c   1/2 || A D^T c - b ||²  +  λ || w ∘ c ||_1

with ``A`` the selection of the measured pixels. Because ``A A^T = I`` and ``D`` is
orthonormal the gradient step has Lipschitz constant 1 and reduces to "put the
measurements back into the current image", so one iteration costs one inverse DCT, one
DCT and a soft threshold: O(N log N) for N pixels.
"""

from __future__ import annotations

import math

import numpy as np

from .._shared.errors import InputError
from .._shared.kernels import kernel_module
from .noise import _default_weight_op, _scale_op
from .offgrid import sample_operator
from .operators import dct2, frequency_weights, idct2

__all__ = ["bp_dct"]


def _check_iters(n_iter, n_stages, tol):
    if int(n_iter) != n_iter or n_iter < 1:
        raise InputError(f"n_iter must be a positive integer, got {n_iter!r}")
    if int(n_stages) != n_stages or not (1 <= n_stages <= n_iter):
        raise InputError(f"n_stages must be an integer between 1 and n_iter, got {n_stages!r}")
    if not (tol >= 0):
        raise InputError(f"tol must be >= 0, got {tol!r}")


def _kernels(backend):
    return kernel_module(__package__, "fista", backend)


def _fista(op, y, lam, w, n_iter, n_stages, tol, dtype, x0=None, lam0=None, keep_stages=0,
           backend="numba", callback=None):
    """FISTA with geometric continuation on λ, in normalised units.

    ``op`` is a :class:`~afmscan.recon.offgrid.SampleOperator`, ``y`` the normalised
    values. On the grid the gradient step is "put the measurements back" (``A A^T = I``);
    off the grid it is ``x - A^T (A x - y) / L`` with ``L = ||A||²``. ``x0`` warm-starts
    the coefficients; ``lam0`` is the first stage's λ (default half the largest weighted
    correlation). Returns the final image and, if ``keep_stages``, a list of
    ``(λ, image)`` at the end of the last ``keep_stages`` stages. ``callback(λ, image)`` is
    called at the end of each of those stages; when it returns True the run stops there.
    """
    k = _kernels(backend)
    shape = op.shape
    idx = op.index
    y = np.asarray(y, dtype)
    if idx is None:
        step = dtype(1.0 / op.norm2())
        mat, mat_t = op._pair(np.dtype(dtype).type)
    pos = w > 0
    if x0 is None:
        x = op.adjoint(y).astype(dtype) if idx is None else np.zeros(shape, dtype)
        if idx is not None:
            x.reshape(-1)[idx] = y
        g = dct2(x)
        if lam0 is None:
            lam0 = 0.5 * float(np.max(np.abs(g[pos]) / w[pos])) if pos.any() else lam
        c = np.zeros(shape, dtype=dtype)
    else:
        c = dct2(np.asarray(x0, dtype)).astype(dtype)
        if lam0 is None:
            lam0 = 4.0 * lam
    lams = np.geomspace(max(lam0, lam), lam, n_stages)
    per = np.full(n_stages, n_iter // n_stages)
    per[-1] += n_iter - per.sum()
    z = c.copy()
    kept = []
    for stage, (lam_k, n_k) in enumerate(zip(lams, per)):
        thr = (lam_k * w).astype(dtype)
        t = 1.0
        for _ in range(int(n_k)):
            x = idct2(z)
            xf = x.reshape(-1)
            if idx is not None:
                xf[idx] = y                            # x + A^T (b - A x): measurements back in
            else:
                xf -= step * (mat_t @ (mat @ xf - y))
            g = dct2(x)
            t_new = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))   # Python float: keeps dtype
            d2, c2 = k.fista_step(g, c, z, thr, dtype((t - 1.0) / t_new))
            t = t_new
            if stage == n_stages - 1 and tol > 0 and c2 > 0 and d2 <= tol * tol * c2:
                break
        if stage >= n_stages - keep_stages:
            xk = idct2(c)
            kept.append((float(lam_k), xk))
            if callback is not None and callback(float(lam_k), xk):
                return xk, kept
    return idct2(c), kept


def bp_dct(values, rows, cols, shape, *, lam=None, noise_m=None, weights="uniform",
           n_iter=150, n_stages=8, tol=1e-4, dtype=np.float32, operator="bilinear",
           backend="numba"):
    """Reconstruct an image by basis pursuit denoising in the 2-D DCT domain.

    Solves ``min_c 1/2 ||A D^T c - b||² + λ ||w ∘ c||_1`` by FISTA with continuation
    (λ decreases geometrically from half the largest correlation to its final value over
    ``n_stages`` stages, momentum restarted at each stage) and returns ``D^T c``.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights in metres.
    rows, cols : array_like, shape (n,)
        Where they were measured, in pixel units (fractional allowed; see
        :func:`afmscan.recon.offgrid.sample_operator`).
    shape : tuple of int
        ``(rows, cols)`` of the output image.
    lam : float, optional
        Final weight λ as a fraction of the measured height range (dimensionless).
        Default: the noise level estimated from the samples
        (:func:`afmscan.recon.noise.estimate_noise`) over the range, at least
        ``LAMBDA_FLOOR`` = 1e-3.
    noise_m : float, optional
        Known noise standard deviation in metres; replaces the estimate for the default λ.
    weights : {"uniform", "frequency"}
        ``"uniform"``: plain basis pursuit (the literature's). ``"frequency"``: weights
        growing with spatial frequency (:func:`afmscan.recon.operators.frequency_weights`),
        the weighted ℓ1 prior of a 1/f spectrum. The mean is never penalised.
    n_iter : int
        Total FISTA iterations over all stages (default 150).
    n_stages : int
        Continuation stages (default 8).
    tol : float
        Stop the last stage when ``||c_k - c_{k-1}|| <= tol ||c_k||`` (default 1e-4).
    dtype : numpy dtype
        Working precision (default float32; the data are scaled to unit range first).
    operator : {"bilinear", "nearest"}
        Forward operator: bilinear interpolation at the measured positions (default), or
        rounding to the nearest pixel.
    backend : {"numba", "numpy"}
        The fused FISTA step (:mod:`._fista_kernel`) or its pure-numpy twin.

    Returns
    -------
    ndarray of float64, shape ``shape``
        The reconstructed heights, metres. A complete raster is returned as measured.

    References
    ----------
    .. [1] S. B. Andersson and L. Y. Pao, "Non-raster sampling in atomic force microscopy:
       a compressed sensing approach", Proc. American Control Conference, 2012.
    .. [2] R. A. Braker, Y. Luo, L. Y. Pao and S. B. Andersson, "Hardware demonstration of
       atomic force microscopy imaging via compressive sensing and μ-path scans",
       Proc. American Control Conference, 2018.
    .. [3] A. Beck and M. Teboulle, "A fast iterative shrinkage-thresholding algorithm for
       linear inverse problems", SIAM J. Imaging Sci. 2(1), 183-202, 2009.
    .. [4] S. Becker, J. Bobin and E. J. Candès, "NESTA: a fast and accurate first-order
       method for sparse recovery", SIAM J. Imaging Sci. 4(1), 1-39, 2011 (continuation).
    """
    _check_iters(n_iter, n_stages, tol)
    op = sample_operator(values, rows, cols, shape, operator)
    return _fit(op, lam=lam, noise_m=noise_m, weights=weights, n_iter=n_iter, n_stages=n_stages,
                tol=tol, dtype=dtype, backend=backend)


def _fit(op, *, lam=None, noise_m=None, weights="frequency", n_iter=150, n_stages=8, tol=1e-4,
         dtype=np.float32, backend="numba", x0=None, keep_stages=0, lam0=None, callback=None):
    """:func:`bp_dct` on a built operator (metres in and out).

    With ``keep_stages`` returns ``(image, [(λ, image), ...])`` for the last stages.
    """
    if op.is_complete:
        img = op.image()
        return (img, [(float("nan"), img)]) if keep_stages else img
    offset, scale = _scale_op(op)
    lam_n = _default_weight_op(op, scale, noise_m) if lam is None else float(lam)
    if not (lam_n > 0):
        raise InputError(f"lam must be > 0, got {lam!r}")
    dtype = np.dtype(dtype).type
    w = frequency_weights(op.shape, weights, dtype=dtype)
    y = (op.values - offset) / scale
    x0n = None if x0 is None else (np.asarray(x0, np.float64) - offset) / scale
    cb = None if callback is None else (lambda lk, xk: callback(lk, xk.astype(np.float64) * scale
                                                                 + offset))
    x, kept = _fista(op, y, lam_n, w, int(n_iter), int(n_stages), float(tol), dtype, x0=x0n,
                     lam0=lam0, keep_stages=keep_stages, backend=backend, callback=cb)
    out = x.astype(np.float64) * scale + offset
    if keep_stages:
        return out, [(lk, xk.astype(np.float64) * scale + offset) for lk, xk in kept]
    return out
