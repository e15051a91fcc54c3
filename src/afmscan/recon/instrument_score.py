"""Scoring an image as the NPXY100A authors scored theirs against a 1 Hz raster (issue 26, item 3).

The chain (:func:`score_as_instrument`, every step a keyword option): level the reference raster
(:func:`afmscan.recon.reference_level.level_reference_raster`), TV (ROF) filter the image
(:func:`rof_filter`), crop 30 px on each side, align by integer-pixel normalised
cross-correlation (:func:`align_integer`), remove each image's mean and take PSNR and SSIM with
the peak (data range) ``max - min`` over both mean-removed images (:func:`instrument_psnr_ssim`).
The μ-path referencing of the samples (:func:`~afmscan.recon.reference_level.reference_mupaths`)
happens before reconstruction, so it is the caller's step.

scikit-image does the work: ``restoration.denoise_tv_chambolle`` (ROF), ``feature.match_template``
(normalised cross-correlation, as MATLAB's ``normxcorr2``) and ``metrics``' PSNR and SSIM.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from .reference_level import _check_image, level_reference_raster
from scipy.ndimage import gaussian_filter

__all__ = ["rof_filter", "align_integer", "instrument_psnr_ssim", "score_as_instrument"]


def rof_filter(img, weight_m):
    """Total-variation (Rudin-Osher-Fatemi) filter of a height map.

    Minimises ``1/2 ||u - img||^2 + weight_m * TV(u)`` (isotropic TV over pixel differences,
    Chambolle's projection algorithm). The image is scaled to unit peak-to-peak for the solver
    and back, so ``weight_m`` is in metres of height and the result scales with the input.

    Parameters
    ----------
    img : array_like, shape (rows, cols)
        Heights, metres.
    weight_m : float
        TV weight, metres (> 0); larger smooths more.

    Returns
    -------
    ndarray
        The filtered heights, metres.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> clean = np.zeros((32, 32)); clean[8:24, 8:24] = -20e-9
    >>> noisy = clean + rng.normal(0, 1e-9, clean.shape)
    >>> bool(np.std(rof_filter(noisy, 1e-9) - clean) < 0.5 * np.std(noisy - clean))
    True

    References
    ----------
    L. Rudin, S. Osher, E. Fatemi, Physica D 60 (1992) 259-268; A. Chambolle, J. Math. Imaging
    Vis. 20 (2004) 89-97 (scikit-image's ``denoise_tv_chambolle``, which :func:`_tv_chambolle`
    equals).
    """
    z = _check_image(img, "img")
    if not (np.isfinite(weight_m) and weight_m > 0):
        raise InputError(f"weight_m must be a positive height in metres, got {weight_m!r}")
    scale = float(np.ptp(z))
    if scale == 0:
        return z.copy()
    return _tv_chambolle(z / scale, weight_m / scale, max_iter=500) * scale


def _tv_chambolle(image, weight, eps=2e-4, max_iter=200):
    """Chambolle's projection algorithm for 2-D ROF denoising, stopped as scikit-image stops it.

    The same iteration and stopping rule as ``skimage.restoration.denoise_tv_chambolle`` (step
    ``1/4``, the dual field ``p`` updated by ``(p - tau grad u) / (1 + tau |grad u| / weight)``,
    stop when the energy changes by less than ``eps`` times its first value), written here
    because importing ``skimage.restoration`` pulls in ``scipy.stats``: ~1.3 s of every imaging
    run for a filter that takes 0.1 s. Tested against scikit-image's.
    """
    u0 = np.asarray(image, float)
    p = np.zeros((2,) + u0.shape)
    g = np.zeros_like(p)
    d = np.zeros_like(u0)
    out = u0
    tau = 0.25
    e_init = e_prev = None
    for i in range(int(max_iter)):
        if i > 0:
            d = -p.sum(0)                       # the negative divergence of p (backward differences)
            d[1:, :] += p[0, :-1, :]
            d[:, 1:] += p[1, :, :-1]
            out = u0 + d
        else:
            out = u0
        energy = float(np.sum(d * d))
        g[0, :-1, :] = np.diff(out, axis=0)     # forward differences (zero on the last row/column)
        g[1, :, :-1] = np.diff(out, axis=1)
        norm = np.sqrt(np.sum(g * g, axis=0))[None]
        energy += weight * float(norm.sum())
        norm *= tau / weight
        norm += 1.0
        p -= tau * g
        p /= norm
        energy /= u0.size
        if i == 0:
            e_init = e_prev = energy
        elif abs(e_prev - energy) < eps * e_init:
            break
        else:
            e_prev = energy
    return out


def _overlap(shape, shift):
    """Slices (reference, image) of the overlap when ``image[i + dy, j + dx] ~ reference[i, j]``."""
    (rows, cols), (dy, dx) = shape, shift
    ref = (slice(max(0, -dy), rows - max(0, dy)), slice(max(0, -dx), cols - max(0, dx)))
    img = (slice(max(0, dy), rows - max(0, -dy)), slice(max(0, dx), cols - max(0, -dx)))
    return ref, img


def align_integer(reference, image, max_shift_px):
    """Integer-pixel alignment by normalised cross-correlation.

    The central part of ``image`` (``max_shift_px`` in from each side) is matched against
    ``reference`` at every shift up to ``max_shift_px`` in each direction; the shift with the
    highest normalised cross-correlation wins.

    Parameters
    ----------
    reference, image : array_like, shape (rows, cols)
        Heights, metres, same shape.
    max_shift_px : int
        Largest shift searched, pixels (``2 * max_shift_px + 2 <= min(rows, cols)``).

    Returns
    -------
    shift_px : (int, int)
        ``(dy, dx)`` with ``image[i + dy, j + dx] ~ reference[i, j]`` (``image`` is
        ``np.roll(reference, (dy, dx), (0, 1))`` inside the overlap).
    reference_crop, image_crop : ndarray
        The overlapping parts, same shape, pixel for pixel aligned.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> ref = rng.normal(size=(40, 40))
    >>> shift, a, b = align_integer(ref, np.roll(ref, (3, -2), (0, 1)), 5)
    >>> shift, a.shape, bool(np.array_equal(a, b))
    ((3, -2), (37, 38), True)

    References
    ----------
    J. P. Lewis, "Fast normalized cross-correlation", Vision Interface (1995) (what scikit-image's
    ``match_template`` and MATLAB's ``normxcorr2`` compute; :func:`_ncc_shifts`).
    """
    ref = _check_image(reference, "reference")
    img = _check_image(image, "image")
    if ref.shape != img.shape:
        raise InputError(f"reference and image must be the same shape, got {ref.shape} and {img.shape}")
    s = int(max_shift_px)
    if s != max_shift_px or s < 0 or 2 * s + 2 > min(ref.shape):
        raise InputError(f"max_shift_px must be an integer 0..{(min(ref.shape) - 2) // 2} for a "
                         f"{ref.shape[0]}x{ref.shape[1]} image, got {max_shift_px!r}")
    template = img[s:img.shape[0] - s, s:img.shape[1] - s]
    ncc = _ncc_shifts(ref, template, 2 * s + 1)
    a, b = np.unravel_index(int(np.argmax(ncc)), ncc.shape)
    shift = (s - int(a), s - int(b))
    rs, is_ = _overlap(ref.shape, shift)
    return shift, ref[rs], img[is_]


def _ncc_shifts(ref, template, n):
    """Normalised cross-correlation of ``template`` over the ``n x n`` top-left placements in ``ref``.

    What scikit-image's ``match_template`` computes (Lewis' fast NCC: one FFT correlation, window
    sums from integral images) for the few placements the alignment needs; written here with
    numpy's FFT because importing ``skimage.feature`` and ``scipy.signal`` for it cost ~0.5 s of
    every imaging run. A flat window or template gives -inf (never chosen).
    """
    th, tw = template.shape
    t = template - template.mean()
    t_ss = float(np.sum(t * t))
    shape = ref.shape
    corr = np.fft.irfft2(np.fft.rfft2(ref) * np.conj(np.fft.rfft2(t, shape)), shape)[:n, :n]
    ii = np.pad(np.cumsum(np.cumsum(ref, 0), 1), ((1, 0), (1, 0)))
    ii2 = np.pad(np.cumsum(np.cumsum(ref * ref, 0), 1), ((1, 0), (1, 0)))

    def box(c):
        return c[th:th + n, tw:tw + n] - c[:n, tw:tw + n] - c[th:th + n, :n] + c[:n, :n]

    s1, s2 = box(ii), box(ii2)
    var = np.maximum(s2 - s1 * s1 / (th * tw), 0.0)
    den = np.sqrt(var * t_ss)
    with np.errstate(invalid="ignore", divide="ignore"):
        ncc = np.where(den > 1e-12 * max(float(np.max(den)), 1e-300), corr / den, -np.inf)
    return ncc


def _ssim_gaussian(a, b, data_range, sigma=1.5, truncate=3.5):
    """Mean SSIM with Wang et al.'s Gaussian window (MATLAB's ``ssim``): scikit-image's
    ``structural_similarity(..., gaussian_weights=True, sigma=1.5, use_sample_covariance=False)``,
    the same operations in the same order; written here because importing ``skimage.metrics``
    for it pulls in ``scipy.stats`` (~0.5 s of every imaging run). Tested against scikit-image's.
    """
    def f(x):
        return gaussian_filter(x, sigma, mode="reflect", truncate=truncate)

    ux, uy = f(a), f(b)
    vx = f(a * a) - ux * ux
    vy = f(b * b) - uy * uy
    vxy = f(a * b) - ux * uy
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    s = ((2 * ux * uy + c1) * (2 * vxy + c2)) / ((ux ** 2 + uy ** 2 + c1) * (vx + vy + c2))
    pad = int(truncate * sigma + 0.5)
    return float(s[pad:s.shape[0] - pad, pad:s.shape[1] - pad].mean(dtype=np.float64))


def _crop(z, crop_px):
    return z[crop_px:z.shape[0] - crop_px, crop_px:z.shape[1] - crop_px]


def instrument_psnr_ssim(reference, image, crop_px=30, *, align=True, max_shift_px=20):
    """PSNR and SSIM the way the NPXY100A authors computed them (MATLAB ``psnr``/``ssim``).

    Crop ``crop_px`` on each side of both images, align them by integer-pixel normalised
    cross-correlation within the crop (:func:`align_integer`; the overlap is compared), remove
    each image's mean, and take the peak ``L = max - min`` over the two mean-removed images
    together. ``PSNR = 10 log10(L^2 / MSE)``; SSIM with Wang et al.'s parameters as MATLAB's
    ``ssim`` (11 x 11 Gaussian window of sigma 1.5, K1 = 0.01, K2 = 0.03, population
    covariances), averaged over the pixels whose window fits in the image (scikit-image crops
    the 5 px border where MATLAB pads by replication).

    Parameters
    ----------
    reference, image : array_like, shape (rows, cols)
        Heights, metres, same shape.
    crop_px : int
        Pixels cropped from each side before the comparison.
    align : bool
        Align by cross-correlation (else compare pixel for pixel, shift ``(0, 0)``).
    max_shift_px : int
        Largest shift searched, pixels.

    Returns
    -------
    dict
        ``psnr_db``, ``ssim``, ``shift_px`` ``[dy, dx]`` (as :func:`align_integer`),
        ``crop_px``, ``compared_shape`` and ``data_range_m`` (the peak L, metres).

    Examples
    --------
    >>> ref = np.zeros((80, 80)); ref[20:50, 30:60] = -20e-9
    >>> r = instrument_psnr_ssim(ref, np.roll(ref, (2, 1), (0, 1)) + 0.1e-9, crop_px=5)
    >>> r["shift_px"], r["psnr_db"] > 200, round(r["ssim"], 9)     # equal up to rounding
    ([2, 1], True, 1.0)

    References
    ----------
    Z. Wang, A. C. Bovik, H. R. Sheikh, E. P. Simoncelli, IEEE Trans. Image Process. 13 (2004)
    600-612; the calibration data's ``scoring.comparison`` (issue 26, item 3).
    """
    ref = _check_image(reference, "reference")
    img = _check_image(image, "image")
    if ref.shape != img.shape:
        raise InputError(f"reference and image must be the same shape, got {ref.shape} and {img.shape}")
    c = int(crop_px)
    if c != crop_px or c < 0 or min(ref.shape) - 2 * c < 11 + 2 * (max_shift_px if align else 0):
        raise InputError(f"crop_px must be an integer >= 0 leaving at least 11 px (plus the shifts) of a "
                         f"{ref.shape[0]}x{ref.shape[1]} image, got {crop_px!r}")
    ref, img = _crop(ref, c), _crop(img, c)
    shift = (0, 0)
    if align:
        shift, ref, img = align_integer(ref, img, max_shift_px)
    ref = ref - ref.mean()
    img = img - img.mean()
    peak = float(max(ref.max(), img.max()) - min(ref.min(), img.min()))
    if peak <= 0:
        raise InputError("both images are constant: PSNR and SSIM are undefined")
    mse = float(np.mean((ref - img) ** 2))
    psnr = float("inf") if mse == 0 else float(10 * np.log10(peak * peak / mse))
    ssim = _ssim_gaussian(ref, img, peak)
    return {"psnr_db": psnr, "ssim": ssim, "shift_px": list(shift), "crop_px": c,
            "compared_shape": list(ref.shape), "data_range_m": peak}


def score_as_instrument(reference_raster, image, *, level_reference=True, flat_columns=None,
                        rof_weight_m=None, crop_px=30, align=True, max_shift_px=20):
    """Score ``image`` against a reference raster by the instrument's protocol (each step optional).

    Parameters
    ----------
    reference_raster : array_like, shape (rows, cols)
        The reference (1 Hz) raster heights, metres, as measured.
    image : array_like, same shape
        The image scored (a reconstruction from referenced μ-path samples), metres.
    level_reference : bool
        Level the reference (:func:`~afmscan.recon.reference_level.level_reference_raster`).
    flat_columns : (int, int), optional
        Its pinned columns (default: chosen automatically).
    rof_weight_m : float, optional
        ROF-filter ``image`` with this weight, metres (:func:`rof_filter`); None: no filter.
    crop_px, align, max_shift_px
        As :func:`instrument_psnr_ssim`.

    Returns
    -------
    dict
        :func:`instrument_psnr_ssim`'s keys plus ``flat_columns`` (or None) and ``steps``
        (``level_reference``, ``rof``, ``crop``, ``align``: which ran).

    Examples
    --------
    >>> ref = np.zeros((90, 90)); ref[30:50, 20:40] = -20e-9; ref[55:75, 50:70] = -20e-9
    >>> drifted = ref + np.arange(90)[:, None] * 1e-10      # the reference raster drifted
    >>> r = score_as_instrument(drifted, np.roll(ref, 1, 1), crop_px=10, max_shift_px=5)
    >>> r["psnr_db"] > 200, r["shift_px"], r["flat_columns"], r["steps"]["level_reference"]
    (True, [0, 1], [0, 45], True)

    References
    ----------
    Issue 26, item 3; the calibration data's ``scoring`` block.
    """
    ref = _check_image(reference_raster, "reference_raster")
    img = _check_image(image, "image")
    cols = None
    if level_reference:
        ref, cols = level_reference_raster(ref, flat_columns)
    if rof_weight_m is not None:
        img = rof_filter(img, rof_weight_m)
    out = instrument_psnr_ssim(ref, img, crop_px, align=align, max_shift_px=max_shift_px)
    out["flat_columns"] = None if cols is None else list(cols)
    out["steps"] = {"level_reference": bool(level_reference), "rof": rof_weight_m is not None,
                    "crop": crop_px > 0, "align": bool(align)}
    return out
