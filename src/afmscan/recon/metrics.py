"""Image quality metrics with the AFM compressed-sensing convention."""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError

__all__ = ["image_metrics"]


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
    from scipy.ndimage import uniform_filter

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
