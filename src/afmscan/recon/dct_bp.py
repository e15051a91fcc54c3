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
from .noise import _default_weight, _scale
from .operators import dct2, frequency_weights, idct2, sample_set

__all__ = ["bp_dct"]


def _check_iters(n_iter, n_stages, tol):
    if int(n_iter) != n_iter or n_iter < 1:
        raise InputError(f"n_iter must be a positive integer, got {n_iter!r}")
    if int(n_stages) != n_stages or not (1 <= n_stages <= n_iter):
        raise InputError(f"n_stages must be an integer between 1 and n_iter, got {n_stages!r}")
    if not (tol >= 0):
        raise InputError(f"tol must be >= 0, got {tol!r}")


def _fista(y_idx, idx, shape, lam, w, n_iter, n_stages, tol, dtype):
    """FISTA with geometric continuation on λ; returns the image in normalised units."""
    x = np.zeros(shape, dtype=dtype)
    xf = x.reshape(-1)
    xf[idx] = y_idx
    g = dct2(x)
    pos = w > 0
    lam0 = 0.5 * float(np.max(np.abs(g[pos]) / w[pos])) if pos.any() else lam
    lams = np.geomspace(max(lam0, lam), lam, n_stages)
    per = np.full(n_stages, n_iter // n_stages)
    per[-1] += n_iter - per.sum()
    c = np.zeros(shape, dtype=dtype)
    z = c
    for stage, (lam_k, n_k) in enumerate(zip(lams, per)):
        thr = (lam_k * w).astype(dtype)
        t = 1.0
        for _ in range(int(n_k)):
            x = idct2(z)
            x.reshape(-1)[idx] = y_idx            # x + A^T (b - A x): measurements back in
            g = dct2(x)
            c_new = np.abs(g)                     # soft threshold, in place
            c_new -= thr
            np.maximum(c_new, 0.0, out=c_new)
            np.copysign(c_new, g, out=c_new)
            t_new = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))   # Python float: keeps dtype
            diff = c_new - c
            z = c_new + ((t - 1.0) / t_new) * diff
            c, t = c_new, t_new
            if stage == n_stages - 1 and tol > 0:
                nc = float(np.linalg.norm(c))
                if nc > 0 and float(np.linalg.norm(diff)) <= tol * nc:
                    break
    return idct2(c)


def bp_dct(values, rows, cols, shape, *, lam=None, noise_m=None, weights="uniform",
           n_iter=150, n_stages=8, tol=1e-4, dtype=np.float32):
    """Reconstruct an image by basis pursuit denoising in the 2-D DCT domain.

    Solves ``min_c 1/2 ||A D^T c - b||² + λ ||w ∘ c||_1`` by FISTA with continuation
    (λ decreases geometrically from half the largest correlation to its final value over
    ``n_stages`` stages, momentum restarted at each stage) and returns ``D^T c``.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights in metres.
    rows, cols : array_like, shape (n,)
        Where they were measured, in pixel units; fractional positions are rounded to the
        nearest pixel and samples on the same pixel averaged.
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
    s = sample_set(values, rows, cols, shape)
    if s.is_complete:
        return s.image()
    offset, scale = _scale(s)
    lam_n = _default_weight(s, scale, noise_m) if lam is None else float(lam)
    if not (lam_n > 0):
        raise InputError(f"lam must be > 0, got {lam!r}")
    w = frequency_weights(s.shape, weights, dtype=dtype)
    y_idx = ((s.values - offset) / scale).astype(dtype)
    x = _fista(y_idx, s.index, s.shape, lam_n, w, int(n_iter), int(n_stages), float(tol), dtype)
    return x.astype(np.float64) * scale + offset
