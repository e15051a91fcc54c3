"""The reconstruction benchmark's cases: one per image x pattern x fraction x method, each
sampled by a seed of its own (all methods see the same samples), reconstructed and scored."""

from __future__ import annotations

import time
import zlib

import numpy as np

from .._shared.errors import InputError
from ..plan.patterns import mupaths, random_pixels
from ..recon.api import reconstruct
from ..recon.metrics import image_metrics
from .recon_images import image_set


PATTERNS = ("random", "mupath")

def case_seed(*parts):
    return zlib.crc32("|".join(str(p) for p in parts).encode()) & 0x7FFFFFFF


def mupath_length_px(size, mupath_px):
    px = round(51 * size / 512) if mupath_px is None else int(mupath_px)
    return max(1, min(size, px))


def make_cases(images, fractions, patterns, methods, *, mupath_px=None, seed=0):
    """The benchmark cases: one dict per image x pattern x fraction x method.

    The sampling pattern of a case depends only on (image, size, pattern, fraction,
    seed) — all methods see the same samples — through a CRC-32 of those values.
    """
    cases = []
    for im in images:
        for pat in patterns:
            for frac in fractions:
                s = case_seed(im["name"], im["size"], pat, f"{float(frac):.6f}", seed)
                for m in methods:
                    cases.append({"image": im["name"], "set": image_set(im["name"]),
                                  "size": im["size"],
                                  "upsampled": im["upsampled"], "pattern": pat,
                                  "fraction": float(frac), "method": m, "seed": s,
                                  "mupath_px": mupath_length_px(im["size"], mupath_px)
                                  if pat == "mupath" else None})
    return cases


def sampled_cases(images, fractions, patterns, *, seed=0):
    """Each image x pattern x fraction of the benchmark once (no method), with its sampling mask.

    Yields ``(image, case, mask)``: the image's dict, the case as :func:`make_cases` makes it
    (``method`` None) and :func:`case_mask` of it: the bench's samples, for studies of one method.

    Examples
    --------
    >>> import numpy as np
    >>> ims = [{"name": "a", "size": 64, "upsampled": False, "z": np.zeros((64, 64))}]
    >>> [(c["pattern"], round(float(m.mean()), 2)) for _, c, m in sampled_cases(ims, [0.1], ["random", "mupath"])]
    [('random', 0.1), ('mupath', 0.1)]
    """
    by_key = {(im["name"], im["size"]): im for im in images}
    for case in make_cases(images, fractions, patterns, [None], seed=seed):
        im = by_key[(case["image"], case["size"])]
        yield im, case, case_mask(im["z"].shape, case)


def case_mask(shape, case):
    if case["pattern"] == "random":
        return random_pixels(shape, case["fraction"], case["seed"])
    if case["pattern"] == "mupath":
        return mupaths(shape, case["fraction"], case["mupath_px"], case["seed"])[0]
    raise InputError(f"unknown pattern {case['pattern']!r}; use {', '.join(PATTERNS)}")


def run_case(z, case, keep=False):
    """Sample ``z`` as the case says, reconstruct, time and score it.

    Parameters
    ----------
    z : ndarray
        Levelled reference heights, metres.
    case : dict
        From :func:`make_cases`.
    keep : bool
        Also return the reconstruction (float32) under ``"recon"``.

    Returns
    -------
    dict
        The case plus ``fraction_actual``, ``psnr_db``, ``ssim``, ``rel_error``,
        ``time_s`` (wall time of the reconstruction call alone), ``cpu_s`` (its process CPU
        time, less sensitive to other jobs on a shared machine); for ``auto`` also
        ``choice``, ``choice_params`` and ``holdout_rms_m``.
    """
    mask = case_mask(z.shape, case)
    rows, cols = np.nonzero(mask)
    vals = z[mask]
    t0 = time.perf_counter()
    c0 = time.process_time()
    res = reconstruct(vals, rows, cols, z.shape, method=case["method"], return_info=True)
    dt = time.perf_counter() - t0
    cpu = time.process_time() - c0
    est = res.image
    out = dict(case)
    out.update(image_metrics(z, est))
    out["time_s"] = dt
    out["cpu_s"] = cpu
    if case["method"] == "auto":
        out["choice"] = res.method
        out["choice_params"] = res.params
        out["holdout_rms_m"] = res.holdout_rms_m
    out["fraction_actual"] = float(mask.mean())
    if keep:
        out["recon"] = est.astype(np.float32)
    return out
