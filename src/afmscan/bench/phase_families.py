"""The synthetic images of the phase-transition bench and their success criteria.

Two families, each with a sparsity ``k`` that the phase diagram's ρ = k/m counts:

``dct``
    Exactly ``k``-sparse in the orthonormal 2-D DCT: a support of ``k`` coefficients drawn
    uniformly without repetition among all ``n`` (the mean included), standard Gaussian
    amplitudes. Success: relative ℓ2 error ``||x̂ - x|| / ||x|| <= 1e-2``
    (:data:`DCT_MAX_REL_ERR`).
``pwc``
    Piecewise constant, the family total variation is made for: a sum of random axis-aligned
    rectangles with standard Gaussian heights, added until the anisotropic gradient (forward
    differences down the rows and along the columns) has ``k`` non-zero entries, within
    :data:`PWC_K_SLACK`; the ``k`` reached is returned (ρ is then the reached ``k`` over m).
    Success: PSNR ``>= 30 dB`` (:data:`PWC_MIN_PSNR_DB`) with the true image's peak-to-peak
    range as the peak. Total variation does not place an edge exactly between two sampled pixels
    (pixel sampling is not incoherent with edges), so exact recovery is not the criterion here.
"""

from __future__ import annotations

import numpy as np

from ..recon.operators import idct2
from .._shared.validate import check_choice

__all__ = ["FAMILIES", "DCT_MAX_REL_ERR", "PWC_MIN_PSNR_DB", "PWC_K_SLACK", "dct_sparse", "piecewise_constant",
           "make_image", "score", "gradient_support"]

#: The families of synthetic images.
FAMILIES = ("dct", "pwc")
#: Success for the exactly sparse DCT family: relative ℓ2 error at most this.
DCT_MAX_REL_ERR = 1e-2
#: Success for the piecewise-constant family: PSNR (peak = the true image's range) at least this.
PWC_MIN_PSNR_DB = 30.0
#: A piecewise-constant image may exceed its gradient sparsity target by at most this many entries.
PWC_K_SLACK = 2


def dct_sparse(n_side, k, rng):
    """An ``n_side`` x ``n_side`` image with exactly ``k`` non-zero orthonormal 2-D DCT coefficients.

    Parameters
    ----------
    n_side : int
    k : int
        Support size, ``1 <= k <= n_side**2``; support uniform, amplitudes standard Gaussian.
    rng : numpy.random.Generator

    Returns
    -------
    image : ndarray of float64, shape (n_side, n_side)
    k : int

    Examples
    --------
    >>> from afmscan.recon.operators import dct2
    >>> x, k = dct_sparse(8, 5, np.random.default_rng(0))
    >>> k, int(np.sum(np.abs(dct2(x)) > 1e-12))
    (5, 5)
    """
    n = n_side * n_side
    c = np.zeros(n)
    c[rng.choice(n, size=int(k), replace=False)] = rng.standard_normal(int(k))
    return idct2(c.reshape(n_side, n_side)), int(k)


def gradient_support(x):
    """Number of non-zero forward differences of ``x`` down the rows and along the columns.

    Examples
    --------
    >>> x = np.zeros((6, 6)); x[1:3, 1:3] = 1.0
    >>> gradient_support(x)
    8
    """
    return int(np.count_nonzero(np.diff(x, axis=0)) + np.count_nonzero(np.diff(x, axis=1)))


def piecewise_constant(n_side, k, rng, max_tries=200):
    """A sum of random rectangles whose gradient has about ``k`` non-zero entries.

    Rectangles (sides 1 to ``n_side // 4``, no larger than the remaining budget allows,
    standard Gaussian heights) are added while the gradient support stays within ``k +``
    :data:`PWC_K_SLACK`; it stops at ``k`` or after ``max_tries`` rejected rectangles.

    Returns
    -------
    image : ndarray of float64, shape (n_side, n_side)
    k : int
        The gradient support reached (at least 1).

    Examples
    --------
    >>> x, k = piecewise_constant(32, 40, np.random.default_rng(1))
    >>> k == gradient_support(x) and k <= 40 + PWC_K_SLACK
    True
    """
    x = np.zeros((n_side, n_side))
    s, misses = 0, 0
    top = max(1, n_side // 4)
    while s < k and misses < max_tries:
        side_max = int(np.clip((k - s) // 4, 1, top))
        a, b = rng.integers(1, side_max + 1, size=2)
        r0, c0 = rng.integers(0, n_side - a + 1), rng.integers(0, n_side - b + 1)
        trial = x.copy()
        trial[r0:r0 + a, c0:c0 + b] += rng.standard_normal()
        s_new = gradient_support(trial)
        if s < s_new <= k + PWC_K_SLACK:
            x, s = trial, s_new
        else:
            misses += 1
    if s == 0:          # k below what one rectangle makes: a single corner block
        x[: n_side // 2, : n_side // 2] = 1.0
        s = gradient_support(x)
    return x, s


def make_image(family, n_side, k, rng):
    """``(image, k reached)`` of ``family`` (see the module docstring).

    Examples
    --------
    >>> make_image("dct", 8, 3, np.random.default_rng(0))[1]
    3
    """
    if check_choice("family", family, FAMILIES) == "dct":
        return dct_sparse(n_side, k, rng)
    return piecewise_constant(n_side, k, rng)


def score(family, truth, estimate):
    """``(success, figure)``: relative ℓ2 error for ``dct``, PSNR in dB for ``pwc``.

    Examples
    --------
    >>> x = np.eye(4)
    >>> score("dct", x, 1.001 * x)[0], round(float(score("pwc", x, x + 0.01)[1]), 1)
    (True, 40.0)
    """
    err = np.asarray(estimate, np.float64) - truth
    if family == "dct":
        rel = float(np.linalg.norm(err) / max(np.linalg.norm(truth), 1e-300))
        return bool(rel <= DCT_MAX_REL_ERR), rel
    rmse = float(np.sqrt(np.mean(err * err)))
    peak = float(np.ptp(truth))
    psnr = float("inf") if rmse == 0 else 20.0 * np.log10(peak / rmse) if peak > 0 else float("-inf")
    return bool(psnr >= PWC_MIN_PSNR_DB), psnr
