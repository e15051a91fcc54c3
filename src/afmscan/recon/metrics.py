"""Image quality metrics with the AFM compressed-sensing convention."""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from scipy.ndimage import uniform_filter

__all__ = ["image_metrics", "coverage"]


def image_metrics(ref, est):
    """PSNR, SSIM and relative error of a reconstruction against a reference image.

    AFM convention: both images have their own mean removed (heights have no absolute
    zero) and the data range is the reference's, ``max - min`` of the mean-removed
    reference. PSNR and SSIM are scikit-image's definitions
    (``skimage.metrics.peak_signal_noise_ratio`` and ``structural_similarity`` with their
    default 7 x 7 uniform window, sample covariance, K1 = 0.01, K2 = 0.03), computed here
    with the same operations (a test checks the values against scikit-image's): importing
    ``skimage.metrics`` pulls in ``scipy.stats``, about half a second of every ``afmscan
    image`` run, for these few lines.

    Parameters
    ----------
    ref : array_like, shape (rows, cols)
        Reference (full raster) heights, metres; at least 7 x 7.
    est : array_like, same shape
        Reconstructed heights, metres.

    Returns
    -------
    dict
        ``psnr_db`` (inf for a perfect match), ``ssim`` and ``rel_error``
        ``= ||est - ref|| / ||ref - mean(ref)||`` (without mean removal of ``est``: a
        wrong offset counts).

    Raises
    ------
    ValueError
        For mismatched or non-2-D shapes, non-finite values, or a constant reference.
    """
    ref = np.asarray(ref, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    if ref.ndim != 2 or ref.shape != est.shape:
        raise InputError(f"images must be 2-D and the same shape, got {ref.shape} and {est.shape}")
    if min(ref.shape) < 7:
        raise InputError(f"images must be at least 7x7 for SSIM, got {ref.shape}")
    if not (np.all(np.isfinite(ref)) and np.all(np.isfinite(est))):
        raise InputError("images must be finite")
    r = ref - ref.mean()
    e = est - est.mean()
    data_range = float(r.max() - r.min())
    if data_range <= 0:
        raise InputError("the reference image is constant: PSNR and SSIM are undefined")
    mse = float(np.mean((r - e) ** 2))
    psnr = float("inf") if mse == 0 else float(10 * np.log10((data_range ** 2) / mse))
    ssim = _ssim(r, e, data_range)
    rel = float(np.linalg.norm(est - ref) / np.linalg.norm(r))
    return {"psnr_db": psnr, "ssim": ssim, "rel_error": rel}


def _ssim(im1, im2, data_range, win_size=7, K1=0.01, K2=0.03):
    """Mean SSIM as ``skimage.metrics.structural_similarity`` computes it (uniform window,
    sample covariance, the filter radius cropped from the border)."""
    NP = win_size ** im1.ndim
    cov_norm = NP / (NP - 1)
    ux = uniform_filter(im1, size=win_size)
    uy = uniform_filter(im2, size=win_size)
    uxx = uniform_filter(im1 * im1, size=win_size)
    uyy = uniform_filter(im2 * im2, size=win_size)
    uxy = uniform_filter(im1 * im2, size=win_size)
    vx = cov_norm * (uxx - ux * ux)
    vy = cov_norm * (uyy - uy * uy)
    vxy = cov_norm * (uxy - ux * uy)
    C1 = (K1 * data_range) ** 2
    C2 = (K2 * data_range) ** 2
    A1, A2, B1, B2 = 2 * ux * uy + C1, 2 * vxy + C2, ux ** 2 + uy ** 2 + C1, vx + vy + C2
    S = (A1 * A2) / (B1 * B2)
    pad = (win_size - 1) // 2
    return float(S[pad:-pad, pad:-pad].mean(dtype=np.float64))


def coverage(truth, estimate, std, mask=None):
    """Calibration of an uncertainty map: the fractions of errors within ±1σ and ±2σ.

    For a calibrated Gaussian posterior about 0.683 of the pixels have
    ``|estimate - truth| <= std`` and 0.954 have ``<= 2 std``. No mean is removed (the
    error of the level counts, as the posterior's std includes it or not).

    Parameters
    ----------
    truth, estimate : array_like
        Reference and reconstructed heights (same shape, any units).
    std : array_like
        Per-pixel standard deviation, same shape and units, >= 0.
    mask : array_like of bool, optional
        Count only these pixels (e.g. the unsampled ones).

    Returns
    -------
    dict
        ``within_1sigma``, ``within_2sigma`` (fractions) and ``n`` (pixels counted).

    Raises
    ------
    InputError
        For mismatched shapes, non-finite values, a negative std or an empty mask.

    Examples
    --------
    >>> import numpy as np
    >>> e = np.array([0.5, 1.5, 2.5, -0.2])
    >>> coverage(np.zeros(4), e, np.ones(4))
    {'within_1sigma': 0.5, 'within_2sigma': 0.75, 'n': 4}
    """
    t = np.asarray(truth, np.float64)
    e = np.asarray(estimate, np.float64)
    s = np.asarray(std, np.float64)
    if not (t.shape == e.shape == s.shape):
        raise InputError(f"truth, estimate and std must have one shape, got {t.shape}, {e.shape}, {s.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(e)) and np.all(np.isfinite(s))):
        raise InputError("truth, estimate and std must be finite")
    if np.any(s < 0):
        raise InputError("std must be >= 0")
    m = np.ones(t.shape, bool) if mask is None else np.asarray(mask, bool)
    if m.shape != t.shape or not m.any():
        raise InputError(f"mask must have shape {t.shape} and select at least one pixel")
    err = np.abs(e - t)[m]
    sd = s[m]
    return {"within_1sigma": float(np.mean(err <= sd)), "within_2sigma": float(np.mean(err <= 2 * sd)),
            "n": int(err.size)}
