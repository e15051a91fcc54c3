"""Image quality metrics with the AFM compressed-sensing convention."""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError

__all__ = ["image_metrics"]


def image_metrics(ref, est):
    """PSNR, SSIM and relative error of a reconstruction against a reference image.

    AFM convention: both images have their own mean removed (heights have no absolute
    zero) and the data range is the reference's, ``max - min`` of the mean-removed
    reference. PSNR and SSIM are scikit-image's
    (``skimage.metrics.peak_signal_noise_ratio`` and ``structural_similarity`` with their
    default 7 x 7 window).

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
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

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
    psnr = float("inf") if mse == 0 else float(peak_signal_noise_ratio(r, e, data_range=data_range))
    ssim = float(structural_similarity(r, e, data_range=data_range))
    rel = float(np.linalg.norm(est - ref) / np.linalg.norm(r))
    return {"psnr_db": psnr, "ssim": ssim, "rel_error": rel}
