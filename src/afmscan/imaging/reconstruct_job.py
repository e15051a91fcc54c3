"""``afmscan reconstruct`` as one library call: a user's samples file in, an image file out."""

from __future__ import annotations

import os
import time

import numpy as np

from .._shared.errors import InputError
from .._shared.fileio import check_output
from .._shared.validate import check_choice, check_positive, check_shape
from ..io.samples import read_samples
from ..io.writers import write_gwy, write_image, write_png, WRITERS
from ..recon import BASELINES, DEFAULT_METHOD, METHODS, reconstruct, sample_set
from ..recon.budget import check_recon_budget
from .outputs import GWY_CHANNELS
from ..recon.uncertainty import (sampled_mask, sigma_source, holdout_calibration, HOLDOUT_EVERY, no_uncertainty, UNCERTAINTY_CHANNEL,
                                 UNCERTAINTY_METHODS)
import json

__all__ = ["reconstruct_file"]


def uncertainty_path(out):
    """Where ``afmscan reconstruct`` writes the uncertainty map beside ``out`` (not for ``.gwy``,
    which holds it as a second channel): ``<stem>_uncertainty<ext>``.

    Examples
    --------
    >>> uncertainty_path("/tmp/img.png")
    '/tmp/img_uncertainty.png'
    """
    stem, ext = os.path.splitext(out)
    return f"{stem}_uncertainty{ext}"


#: The largest run report read for a run folder's facts (a report is a few hundred kB).
_MAX_REPORT_BYTES = 16 << 20


def run_folder_grid(samples_path):
    """``(shape, pixel_size_m)`` of the afmscan run folder that holds ``samples_path``, or ``(None, None)``.

    A run folder's ``report.json`` records the specimen's grid and pixel size (``samples.csv``
    alone does not), so ``afmscan reconstruct RUN/samples.csv`` needs neither ``--shape`` nor
    ``--pixel-size``.
    """
    rep = os.path.join(os.path.dirname(os.path.abspath(os.fspath(samples_path))), "report.json")
    try:
        if not os.path.isfile(rep) or os.path.getsize(rep) > _MAX_REPORT_BYTES:
            return None, None
        with open(rep, encoding="utf-8") as fh:
            spec = json.loads(fh.read(_MAX_REPORT_BYTES)).get("specimen") or {}
        shape = tuple(int(v) for v in spec["shape"])
        px = spec.get("pixel_size_m")
        px = tuple(float(v) for v in px) if px else None          # (dy, dx), as Specimen.pixel_size_m
        return (shape if len(shape) == 2 else None), (px if px and len(px) == 2 else None)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None, None


def reconstruct_file(samples_path, out, shape=None, method=None, pixel_size_m=None, lam=None, noise_m=None,
                     force=False, channel=None, calibrate=True, path_offsets=False, uncertainty=False):
    """Rebuild a full image from the heights in ``samples_path`` and write it to ``out``.

    Parameters
    ----------
    samples_path : str
        CSV (``row``, ``col``, ``height``) or NPZ (``mask``, ``values``); see
        :func:`afmscan.io.samples.read_samples`.
    out : str
        ``.npy`` (metres), ``.png``, ``.gwy`` or ``.gsf`` (the last two need ``pixel_size_m``).
    shape : (int, int), optional
        Output grid; default the mask's for NPZ, the run's for the ``samples.csv`` of an afmscan
        run folder (:func:`run_folder_grid`); required for another CSV.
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
    calibrate : bool
        For a method with an uncertainty (``gmrf``): also calibrate it on held-out paths
        (:func:`afmscan.recon.uncertainty.holdout_calibration`: every 8th whole μ-path held out,
        the method refitted on the rest, about the cost of the reconstruction again).
    path_offsets : bool
        Estimate and remove a height offset and slope per path first
        (:mod:`afmscan.recon.path_offsets`); the facts then hold its diagnostics.
    uncertainty : bool
        Give a method without a σ of its own one (:func:`afmscan.recon.methods.borrowed_uncertainty`:
        gmrf's posterior std as the shape, calibrated on the method's held-out residuals; a GMRF
        fit and a second run of the method), written and calibrated as gmrf's.

    Returns
    -------
    dict
        What was done: samples, pixels measured, fraction, shape, method, time, output, and
        ``uncertainty`` (its file, size and held-out calibration; or why there is none).

    Notes
    -----
    With ``gmrf`` the per-pixel posterior std (metres) is written too: as the channel
    "Uncertainty (1 sigma)" of a ``.gwy`` output, else beside it as
    :func:`uncertainty_path` in the same format.
    """
    method = method or DEFAULT_METHOD
    check_choice("method", method, METHODS)
    if not out:
        raise InputError("give the output file with --out FILE.npy|.png|.gwy|.gsf|.tif")
    ext = os.path.splitext(out)[1].lower()
    if ext not in WRITERS:
        raise InputError(f"cannot write {out}: use a .npy, .png, .gwy, .gsf or .tif file name")
    run_shape, run_px = run_folder_grid(samples_path)
    if pixel_size_m is None:
        pixel_size_m = run_px
    if ext in (".gwy", ".gsf", ".tif", ".tiff") and pixel_size_m is None:
        raise InputError(f"{ext} files store the physical size: give --pixel-size (e.g. 10nm)")
    check_output(out, overwrite=force, name="--out")

    with_sd = method in UNCERTAINTY_METHODS or (uncertainty and not path_offsets)
    sd_out = uncertainty_path(out) if with_sd and ext != ".gwy" else None
    if sd_out is not None:
        check_output(sd_out, overwrite=force, name="--out (its uncertainty file)")
    if noise_m is not None:
        noise_m = check_positive(noise_m, "--noise", "m", allow_zero=True)
    if lam is not None:
        lam = check_positive(lam, "--lam", allow_zero=True)
    if pixel_size_m is not None and np.ndim(pixel_size_m) == 0:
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
    elif run_shape is not None:
        shape = run_shape
    else:
        raise InputError("give the output size with --shape ROWSxCOLS (e.g. 512x512)")

    check_recon_budget(shape, method, f"--method {method} on --shape {shape[0]}x{shape[1]}",
                       repeats=2 if with_sd and calibrate else 1)
    s = sample_set(values, rows, cols, shape)       # checks NaN and bounds
    t0 = time.perf_counter()
    res = reconstruct(values, rows, cols, shape, method=method, return_info=True, path_offsets=path_offsets,
                      uncertainty=uncertainty,
                      **params)
    z = res.image
    dt = time.perf_counter() - t0
    title = f"{os.path.basename(samples_path)} ({method})"
    sd = res.uncertainty_m
    if ext == ".gwy":
        # the run folder's channel names: the sample mask, and the posterior std where there is one
        h, w = shape
        dy, dx = (pixel_size_m, pixel_size_m) if np.ndim(pixel_size_m) == 0 else pixel_size_m
        extra = [(GWY_CHANNELS["mask"], sampled_mask(rows, cols, shape).astype(np.float64), "")]
        if sd is not None:
            extra.append((UNCERTAINTY_CHANNEL, sd))
        write_gwy(out, z, w * float(dx), h * float(dy), title, channels=extra, overwrite=force)
    else:
        write_image(out, z, pixel_size_m=pixel_size_m, title=title, overwrite=force)
    unc = _uncertainty(res, method, values, rows, cols, shape, params, calibrate, out if sd_out is None else sd_out)
    if sd_out is not None:
        if ext == ".png":
            write_png(sd_out, sd, pixel_size_m, f"uncertainty σ ({method})", cmap="viridis", zlabel="σ (nm)",
                      zero_based=True, overwrite=force)
        else:
            write_image(sd_out, sd, pixel_size_m=pixel_size_m, title=f"Uncertainty (1 sigma) ({method})",
                        overwrite=force)
    return {"samples": samples_path, "n_samples": int(len(values)), "n_pixels_measured": int(s.index.size),
            "fraction": s.index.size / (shape[0] * shape[1]), "shape": list(shape), "method": method,
            "time_s": dt, "out": out, "height_range_m": float(np.ptp(z)),
            **({"choice": res.summary()} if method == "auto" else {}),
            **({"path_offsets": res.params["path_offsets"]} if path_offsets else {}), "uncertainty": unc}


def _uncertainty(res, method, values, rows, cols, shape, params, calibrate, where):
    """The facts' ``uncertainty``: the std's file and size and its held-out calibration, or why
    there is none."""
    sd = res.uncertainty_m
    if sd is None:
        return no_uncertainty(method)
    out = {"available": True, "method": method, "file": where, "units": "m", **sigma_source(res),
           "mean_std_m": float(np.mean(sd)),
           "median_std_m": float(np.median(sd)), "max_std_m": float(np.max(sd)),
           "mc_rel_error": res.params.get("uncertainty_rel_mc_error")}
    if not calibrate:
        out["calibration"] = {"available": False, "why": "not asked for (--no-calibration)"}
        return out
    try:
        out["calibration"] = holdout_calibration(values, rows, cols, shape, method, HOLDOUT_EVERY, **params)
    except InputError as exc:
        out["calibration"] = {"available": False, "why": str(exc)}
    return out
