"""``afmscan reconstruct`` as one library call: a user's samples file in, an image file out."""

from __future__ import annotations

import os
import time

import numpy as np

from .._shared.errors import InputError
from .._shared.fileio import check_output
from .._shared.validate import check_positive, check_shape

__all__ = ["reconstruct_file"]


def reconstruct_file(samples_path, out, shape=None, method=None, pixel_size_m=None, lam=None, noise_m=None,
                     force=False, channel=None, path_offsets=False):
    """Rebuild a full image from the heights in ``samples_path`` and write it to ``out``.

    Parameters
    ----------
    samples_path : str
        CSV (``row``, ``col``, ``height``) or NPZ (``mask``, ``values``); see
        :func:`afmscan.io.samples.read_samples`.
    out : str
        ``.npy`` (metres), ``.png``, ``.gwy`` or ``.gsf`` (the last two need ``pixel_size_m``).
    shape : (int, int), optional
        Output grid; required for CSV, default the mask's for NPZ.
    method : str, optional
        Default: the library's (:data:`afmscan.recon.api.DEFAULT_METHOD`).
    pixel_size_m : float, optional
    lam, noise_m : float, optional
        Regularisation weight (fraction of the height range) and known noise (metres);
        compressed-sensing methods only.
    force : bool
        Replace an existing ``out``.
    channel : str, optional
        The CSV column (default ``height``) or NPZ array (default ``values``) of the heights.
    path_offsets : bool
        Estimate and remove a height offset and slope per path first
        (:mod:`afmscan.recon.path_offsets`); the facts then hold its diagnostics.

    Returns
    -------
    dict
        What was done: samples, pixels measured, fraction, shape, method, time, output.
    """
    from ..io.samples import read_samples
    from ..io.writers import WRITERS, write_image
    from ..recon import BASELINES, DEFAULT_METHOD, METHODS, reconstruct, sample_set

    method = method or DEFAULT_METHOD
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    if not out:
        raise InputError("give the output file with --out FILE.npy|.png|.gwy|.gsf|.tif")
    ext = os.path.splitext(out)[1].lower()
    if ext not in WRITERS:
        raise InputError(f"cannot write {out}: use a .npy, .png, .gwy, .gsf or .tif file name")
    if ext in (".gwy", ".gsf", ".tif", ".tiff") and pixel_size_m is None:
        raise InputError(f"{ext} files store the physical size: give --pixel-size (e.g. 10nm)")
    check_output(out, overwrite=force, name="--out")
    if noise_m is not None:
        noise_m = check_positive(noise_m, "--noise", "m", allow_zero=True)
    if lam is not None:
        lam = check_positive(lam, "--lam", allow_zero=True)
    if pixel_size_m is not None:
        pixel_size_m = check_positive(pixel_size_m, "--pixel-size", "m")
    params = {}
    if method == "auto" and lam is not None:
        raise InputError("--lam does not apply to auto (it chooses the regularisation from held-out samples)")
    if method == "gmrf" and lam is not None:
        raise InputError("--lam does not apply to gmrf (it fits its weight by the marginal likelihood)")
    if method not in BASELINES:
        if lam is not None:
            params["lam"] = lam
        if noise_m is not None:
            params["noise_m"] = noise_m
    elif lam is not None or noise_m is not None:
        raise InputError(f"--lam and --noise do not apply to the {method} baseline")
    values, rows, cols, file_shape = read_samples(samples_path, channel)
    if shape is not None:
        shape = check_shape(shape, "--shape")
        if file_shape is not None and tuple(file_shape) != tuple(shape):
            raise InputError(f"--shape {shape[0]}x{shape[1]} differs from the mask's "
                             f"{file_shape[0]}x{file_shape[1]} in {samples_path}")
    elif file_shape is not None:
        shape = tuple(file_shape)
    else:
        raise InputError("give the output size with --shape ROWSxCOLS (e.g. 512x512)")
    from ..recon.budget import check_recon_budget

    check_recon_budget(shape, method, f"--method {method} on --shape {shape[0]}x{shape[1]}")
    s = sample_set(values, rows, cols, shape)       # checks NaN and bounds
    t0 = time.perf_counter()
    res = reconstruct(values, rows, cols, shape, method=method, return_info=True, path_offsets=path_offsets,
                      **params)
    z = res.image
    dt = time.perf_counter() - t0
    write_image(out, z, pixel_size_m=pixel_size_m, title=f"{os.path.basename(samples_path)} ({method})",
                overwrite=force)
    return {"samples": samples_path, "n_samples": int(len(values)), "n_pixels_measured": int(s.index.size),
            "fraction": s.index.size / (shape[0] * shape[1]), "shape": list(shape), "method": method,
            "time_s": dt, "out": out, "height_range_m": float(np.ptp(z)),
            **({"choice": res.summary()} if method == "auto" else {}),
            **({"path_offsets": res.params["path_offsets"]} if path_offsets else {})}
