"""Held-out whole μ-paths on a real sub-sampled scan: issue 27's hardware check.

A real μ-path scan has no raster to score against. The protocol: every ``every``-th whole
μ-path (paths as :func:`afmscan.recon.auto.sample_groups` finds them, in acquisition order,
starting with the first) is held out, every method reconstructs from the rest, and each is
scored by its RMS error at the held-out samples (the image taken there by the methods' own
bilinear forward operator), as a ratio against biharmonic's. It is the only evidence a real
scan has; it is biased (a held-out path leaves a wider gap than the unsampled pixels have), which
is what issue 27's selection by calibrated evidence is about.

The shipped case is the seed authors' 2017-08-22 scan of a CS-20NG grating on the NPXY100A stage
(7.3 % of 256², 500 nm μ-paths; ``shared/data/afm/braker/``), its z-piezo signal in volts taken
at 350 nm/V (the data's README).
"""

from __future__ import annotations

import os
import time

import numpy as np

from .._shared.errors import InputError
from .._shared.shared_data import shared_data_path
from .._shared.validate import check_int
from ..io.samples import read_samples
from ..recon.api import get_method, reconstruct
from ..recon.auto import sample_groups
from ..recon.offgrid import sample_operator

__all__ = ["HARDWARE_SCAN", "VOLTS_TO_M", "DEFAULT_METHODS", "default_scan_path", "holdout_check"]

#: The shipped hardware scan, relative to the data folder.
HARDWARE_SCAN = os.path.join("afm", "braker", "cs_hardware_2017-08-22_mupath_7pct.npz")
#: The z piezo's sensitivity of that scan (the data's README: about 350 nm/V).
VOLTS_TO_M = 350e-9
#: The methods scored (biharmonic first: the reference of the ratios).
DEFAULT_METHODS = ("biharmonic", "tps", "wbp", "bp", "bp-tv", "gmrf", "auto")


def default_scan_path():
    """The shipped hardware scan under ``shared/data`` beside the project, if it is there."""
    p = shared_data_path(HARDWARE_SCAN, kind="file")
    return None if p is None else str(p)


def holdout_check(path=None, methods=DEFAULT_METHODS, every=8, volts_to_m=VOLTS_TO_M, channel="values_V",
                  progress=None):
    """Hold out every ``every``-th whole μ-path of a real scan and score each method on it.

    Parameters
    ----------
    path : str, optional
        An ``.npz`` of samples (:func:`afmscan.io.samples.read_samples`: ``mask`` and ``channel``);
        default the shipped hardware scan.
    methods : sequence of str
        Reconstruction methods (:data:`afmscan.recon.api.METHODS`); ``biharmonic`` is added
        first if missing (the ratios' reference).
    every : int
        Hold out paths ``0, every, 2 every, ...`` (at least 2).
    volts_to_m : float
        Scale of ``channel`` to metres (1.0 for heights already in metres).
    channel : str
        The ``.npz`` array of the values.

    Returns
    -------
    dict
        ``file``, ``n_samples``, ``n_paths``, ``n_held_paths``, ``n_held_samples``, and per method
        ``rows``: ``method``, ``holdout_rms_m``, ``ratio`` (to biharmonic), ``wall_s``; for
        ``auto`` also ``chose`` (the candidate it returned), and a second row ``auto (preference)``
        with ``selection="preference"`` (the fixed smooth preference, the default before issue 27).
    """
    path = default_scan_path() if path is None else str(path)
    if path is None:
        raise InputError("bench holdout needs a real μ-path scan: give FILE.npz (the shipped one is "
                         f"shared/data/{HARDWARE_SCAN})")
    every = check_int(every, "--every", minimum=2, maximum=100)
    methods = ["biharmonic"] + [m for m in methods if m != "biharmonic"]
    for m in methods:
        get_method(m)
    vals, rows, cols, shape = read_samples(path, channel=channel)
    if shape is None:
        raise InputError(f"{path}: the hold-out check needs the scan's grid (an .npz with 'mask')")
    vals = vals * float(volts_to_m)
    g = sample_groups(rows, cols)
    held = (g % every) == 0
    if held.all() or not held.any():
        raise InputError(f"{path}: {g.max() + 1} paths: too few to hold out every {every}th")
    test = sample_operator(vals[held], rows[held], cols[held], shape, "bilinear")
    out = {"file": os.path.abspath(path), "shape": list(shape), "n_samples": int(vals.size),
           "n_paths": int(g.max() + 1), "n_held_paths": int(np.unique(g[held]).size),
           "n_held_samples": int(held.sum()), "every": every, "volts_to_m": float(volts_to_m), "rows": []}
    # auto twice: its default selection (calibrated evidence) and the fixed preference (issue 27)
    runs = [(m, {}) for m in methods] + ([("auto", {"selection": "preference"})] if "auto" in methods else [])
    for m, kw in runs:
        label = m if not kw else f"{m} ({kw['selection']})"
        if progress:
            progress(label)
        t0 = time.perf_counter()
        res = reconstruct(vals[~held], rows[~held], cols[~held], shape, method=m, return_info=True, **kw)
        rms = float(np.sqrt(np.mean((test.forward(res.image) - test.values) ** 2)))
        row = {"method": label, "holdout_rms_m": rms, "wall_s": time.perf_counter() - t0}
        if m == "auto":
            row["chose"] = res.method
        out["rows"].append(row)
    ref = out["rows"][0]["holdout_rms_m"]
    for row in out["rows"]:
        row["ratio"] = row["holdout_rms_m"] / ref
    return out
