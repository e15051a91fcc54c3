"""Noise level and scale of measured heights: what the regularisation defaults scale with.

Every solver works on the heights shifted by their mean and divided by their range
(max - min of the measured values), so its weights are dimensionless. The default
weight is the estimated noise level in those units, never below ``LAMBDA_FLOOR``.
"""

from __future__ import annotations

import numpy as np

from .operators import sample_set

__all__ = ["estimate_noise", "LAMBDA_FLOOR", "MIN_TRIPLETS"]

#: Smallest default regularisation weight, as a fraction of the measured height range.
#: A floor keeps first-order solvers fast on almost noise-free data and keeps ``0.1 %``
#: of the range (about 16-bit height resolution on a typical scan) as the tolerance.
LAMBDA_FLOOR = 1e-3

#: Fewest runs of three horizontally adjacent samples needed for a noise estimate.
MIN_TRIPLETS = 24


def _noise_from_samples(s):
    """MAD noise estimate (metres) from second differences of adjacent samples in a row."""
    w = s.shape[1]
    idx = s.index
    if idx.size < 3:
        return float("nan")
    # triplets (j-1, j, j+1) all sampled, within one row (index is sorted)
    mid = (idx[1:-1] - idx[:-2] == 1) & (idx[2:] - idx[1:-1] == 1) & (idx[1:-1] % w != 0) \
        & (idx[1:-1] % w != w - 1)
    if np.count_nonzero(mid) < MIN_TRIPLETS:
        return float("nan")
    v = s.values
    d2 = v[2:][mid] - 2.0 * v[1:-1][mid] + v[:-2][mid]
    mad = np.median(np.abs(d2 - np.median(d2)))
    return float(1.4826 * mad / np.sqrt(6.0))


def estimate_noise(values, rows, cols, shape):
    """Estimate the white-noise level of sampled heights.

    Uses the median absolute deviation of second differences along rows (the fast scan
    axis) over runs of three adjacent measured pixels, which are plentiful on μ-paths and
    occur in random sampling too (about ``fraction²`` of the samples). Second
    differences cancel slopes, so the figure is the noise plus fine texture.

    Parameters
    ----------
    values : array_like, shape (n,)
        Heights in metres.
    rows, cols : array_like, shape (n,)
        Positions in pixel units (rounded to the nearest pixel, duplicates averaged).
    shape : tuple of int
        ``(rows, cols)`` of the grid.

    Returns
    -------
    float
        Noise standard deviation in metres (the units of ``values``), or NaN when fewer
        than ``MIN_TRIPLETS`` runs of three adjacent samples exist.

    References
    ----------
    .. [1] D. L. Donoho and I. M. Johnstone, "Ideal spatial adaptation by wavelet
       shrinkage", Biometrika 81(3), 425-455, 1994 (the MAD / 0.6745 estimator).
    """
    return _noise_from_samples(sample_set(values, rows, cols, shape))


def _scale(s):
    """``(offset, scale)`` mapping the measured heights to zero mean and unit range."""
    offset = float(np.mean(s.values))
    rng = float(np.max(s.values) - np.min(s.values))
    return offset, (rng if rng > 0 else 1.0)


def _default_weight(s, scale, noise_m=None):
    """Default regularisation weight in normalised units: noise / range, floored."""
    sigma = _noise_from_samples(s) if noise_m is None else float(noise_m)
    if not np.isfinite(sigma) or sigma < 0:
        return LAMBDA_FLOOR
    return max(sigma / scale, LAMBDA_FLOOR)


def _scale_op(op):
    """:func:`_scale` of a :class:`~afmscan.recon.offgrid.SampleOperator`."""
    offset = float(np.mean(op.values))
    rng = float(np.max(op.values) - np.min(op.values))
    return offset, (rng if rng > 0 else 1.0)


def _default_weight_op(op, scale, noise_m=None):
    """:func:`_default_weight` of an operator: noise from its samples rounded to pixels."""
    if noise_m is None:
        sigma = _noise_from_samples(sample_set(op.values, op.rows, op.cols, op.shape))
    else:
        sigma = float(noise_m)
    if not np.isfinite(sigma) or sigma < 0:
        return LAMBDA_FLOOR
    return max(sigma / scale, LAMBDA_FLOOR)
