"""How well a per-pixel uncertainty map is calibrated: against a truth, or on held-out paths.

A reconstruction that gives a standard deviation ``σ`` (``gmrf``, or any method asked for one) says that about
0.683 of its errors lie within ±1σ and 0.954 within ±2σ. Two checks of that claim:

* :func:`truth_calibration`, when the true image is known (a simulated scan of a specimen):
  the fractions over the **unsampled** pixels (where the reconstruction interpolates; at the
  sampled pixels the std is the noise's, and the truth is noise-free);
* :func:`holdout_calibration`, when it is not (a user's samples file): every ``every``-th
  whole path (μ-path, line: :func:`.auto.sample_groups`) is held out, the method refitted
  on the rest (its σ too: for ``gmrf`` calibrated again on every 8th path of the rest, for
  the other methods borrowed, :func:`.methods.borrowed_uncertainty`), and its predictions at
  the held-out samples scored against their measured heights with the *predictive* std: the
  calibrated σ (:mod:`.sigma_calibration`) already is one, a raw posterior std gets
  ``√(σ(x)² + σ_n²)`` (a measurement carries the fitted noise ``σ_n`` on top of the image's
  uncertainty); ``σ(x)`` is the bilinear interpolation of the std at the sample's position,
  which bounds the std of the interpolated height from above.

Issue 27's bands are on the unsampled pixels of every reported map and on the hardware scan's
held-out μ-paths; ``research/recon27/coverage_table.py`` measures both (docs/recon.md).

:data:`TARGET_1SIGMA` and :data:`TARGET_2SIGMA` are the bands issue 27 asks for.
"""

from __future__ import annotations

import time

import numpy as np

from .._shared.errors import InputError
from .metrics import coverage
from .api import reconstruct
from .offgrid import sample_operator
from .sigma_calibration import HOLDOUT_EVERY, holdout_split

__all__ = ["truth_calibration", "holdout_calibration", "no_uncertainty", "sigma_source", "sampled_mask", "TARGET_1SIGMA",
           "TARGET_2SIGMA", "HOLDOUT_EVERY", "UNCERTAINTY_METHODS", "UNCERTAINTY_CHANNEL"]

#: Band of the fraction within ±1σ that counts as calibrated (issue 27).
TARGET_1SIGMA = (0.60, 0.76)
#: Band of the fraction within ±2σ that counts as calibrated (issue 27).
TARGET_2SIGMA = (0.90, 0.98)
#: The reconstruction methods that give a per-pixel uncertainty of their own (the others borrow
#: one when asked: ``reconstruct(..., uncertainty=True)``).
UNCERTAINTY_METHODS = ("gmrf",)
#: Title of the uncertainty channel in the ``.gwy`` files written (metres).
UNCERTAINTY_CHANNEL = "Uncertainty (1 sigma)"


def no_uncertainty(method):
    """The report entry of a reconstruction without an uncertainty map.

    Examples
    --------
    >>> no_uncertainty("tps")["why"]
    'no uncertainty: method tps gives none (gmrf gives one)'
    """
    return {"available": False, "method": method,
            "why": f"no uncertainty: method {method} gives none (gmrf gives one)"}


def sigma_source(res):
    """What a result's σ map is, for the reports: ``sigma`` (one line) and ``sigma_calibration``
    (:func:`afmscan.recon.sigma_calibration.calibrate_sigma`'s info, or None for a raw posterior std).

    Examples
    --------
    >>> class R: method = "tps"; params = {"uncertainty_calibration": {"applied": True, "shape_from": "gmrf",
    ...                                                                 "scale": 0.8, "slope_weight": 0.1}}
    >>> sigma_source(R())["sigma"]
    "gmrf's posterior std as the shape, calibrated on the held-out residuals of tps (x0.8, slope weight 0.1)"
    """
    cal = (res.params or {}).get("uncertainty_calibration")
    if not cal or not cal.get("applied"):
        why = f" ({cal['why']})" if cal and cal.get("why") else ""
        return {"sigma": f"{res.method}'s posterior std, uncalibrated{why}", "sigma_calibration": cal}
    how = f"x{cal['scale']:.3g}, slope weight {cal['slope_weight']:.3g}"
    if cal.get("shape_from"):
        text = (f"{cal['shape_from']}'s posterior std as the shape, calibrated on the held-out residuals of "
                f"{cal.get('refit', res.method)} ({how})")
    else:
        text = f"{res.method}'s posterior std, calibrated on its held-out residuals ({how})"
    return {"sigma": text, "sigma_calibration": cal}


def sampled_mask(rows, cols, shape):
    """Pixels that hold a sample (each sample's nearest pixel), as a boolean image.

    Examples
    --------
    >>> sampled_mask([0.2, 1.6], [0.0, 2.4], (3, 3)).astype(int)
    array([[1, 0, 0],
           [0, 0, 0],
           [0, 0, 1]])
    """
    h, w = (int(v) for v in shape)
    r = np.clip(np.rint(np.asarray(rows, float)), 0, h - 1).astype(np.int64)
    c = np.clip(np.rint(np.asarray(cols, float)), 0, w - 1).astype(np.int64)
    m = np.zeros((h, w), bool)
    m[r, c] = True
    return m


def _bands(cov):
    return {"target_1sigma": list(TARGET_1SIGMA), "target_2sigma": list(TARGET_2SIGMA),
            "calibrated": bool(TARGET_1SIGMA[0] <= cov["within_1sigma"] <= TARGET_1SIGMA[1]
                               and TARGET_2SIGMA[0] <= cov["within_2sigma"] <= TARGET_2SIGMA[1])}


def truth_calibration(truth_m, estimate_m, std_m, rows, cols):
    """Fractions of the unsampled pixels whose true error is within ±1σ and ±2σ.

    The mean difference between estimate and truth is removed first: AFM heights are
    relative (the specimen is levelled, the samples may be referenced per path), and the
    std holds the level fixed.

    Parameters
    ----------
    truth_m, estimate_m, std_m : array_like, shape (H, W)
        True heights, reconstruction and its per-pixel std, metres.
    rows, cols : array_like
        The sample positions (pixel units): their nearest pixels are left out.

    Returns
    -------
    dict
        ``against`` ("specimen"), ``over`` ("unsampled pixels"), ``within_1sigma``,
        ``within_2sigma``, ``n`` (pixels), ``mean_std_m`` (the std's mean over them),
        ``rms_error_m``, ``level_removed_m``, the target bands and ``calibrated``.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.zeros((4, 4)); e = np.full((4, 4), 0.5); e[1, 1] = 3.0
    >>> c = truth_calibration(t, e, np.ones((4, 4)), [0], [0])
    >>> c["n"], round(c["within_1sigma"], 3)
    (15, 0.933)
    """
    t = np.asarray(truth_m, np.float64)
    e = np.asarray(estimate_m, np.float64)
    s = np.asarray(std_m, np.float64)
    if not (t.shape == e.shape == s.shape) or t.ndim != 2:
        raise InputError(f"truth, estimate and std must be one 2-D shape, got {t.shape}, {e.shape}, {s.shape}")
    free = ~sampled_mask(rows, cols, t.shape)
    if not free.any():
        raise InputError("every pixel holds a sample: no unsampled pixel to calibrate the uncertainty on")
    level = float(np.mean(e - t))
    cov = coverage(t, e - level, s, free)
    err = (e - level - t)[free]
    return {"against": "specimen", "over": "unsampled pixels", **cov, "mean_std_m": float(np.mean(s[free])),
            "rms_error_m": float(np.sqrt(np.mean(err * err))), "level_removed_m": level, **_bands(cov)}


def holdout_calibration(values, rows, cols, shape, method="gmrf", every=HOLDOUT_EVERY, **params):
    """Calibration of the std where there is no truth: held-out whole paths, refitted.

    Every ``every``-th path (runs of samples along a row, :func:`.auto.sample_groups`; every
    ``every``-th sample when the data are not paths or have fewer than ``2 every`` paths) is
    held out, ``method`` refitted on the rest (its hyper-parameters too), and the held-out
    heights compared with its prediction there, within ±1σ and ±2σ of the predictive std
    ``√(σ(x)² + σ_n²)`` (see the module docstring).

    Parameters
    ----------
    values, rows, cols, shape
        As :func:`afmscan.recon.api.reconstruct`.
    method : str
        Any method: one of :data:`UNCERTAINTY_METHODS` with its own σ, the others with a
        borrowed one (``reconstruct(..., uncertainty=True)``).
    every : int
        Hold out every ``every``-th path, >= 2.
    **params
        Passed to the method.

    Returns
    -------
    dict
        ``against`` ("held-out samples"), ``over`` (what was held out), ``kind`` ("paths" or
        "points"), ``every``, ``n_groups``, ``n_held``, ``within_1sigma``, ``within_2sigma``,
        ``n`` (held-out positions scored; duplicates merged), ``mean_std_m`` (mean predictive
        std), ``rms_error_m``, ``sigma_n_m`` (the refit's noise), the target bands,
        ``calibrated`` and ``time_s`` (the refit).

    Raises
    ------
    InputError
        For ``every < 2``, too few samples to hold some out, or a method whose σ could not be made.

    Examples
    --------
    >>> import numpy as np
    >>> from afmscan.recon.gmrf import sample_prior, range_to_kappa
    >>> z = sample_prior((48, 48), range_to_kappa(12.0), 1.0, seed=0)
    >>> m = np.random.default_rng(0).random(z.shape) < 0.25
    >>> r, c = np.nonzero(m)
    >>> cal = holdout_calibration(z[m], r, c, z.shape)
    >>> cal["kind"], 0.0 <= cal["within_1sigma"] <= cal["within_2sigma"] <= 1.0
    ('points', True)
    """
    if isinstance(every, bool) or int(every) != every or every < 2:
        raise InputError(f"every must be an integer >= 2, got {every!r}")
    every = int(every)
    v = np.asarray(values, np.float64)
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    held, kind, n_groups = holdout_split(r, c, every)
    if held.sum() < 4 or (~held).sum() < 8:
        raise InputError(f"{v.size} samples are too few to hold every {every}th {kind[:-1]} out "
                         f"({int(held.sum())} held out)")
    t0 = time.perf_counter()
    res = reconstruct(v[~held], r[~held], c[~held], shape, method=method, return_info=True,
                      uncertainty=method not in UNCERTAINTY_METHODS, **params)
    if res.uncertainty_m is None:
        raise InputError(f"method {method!r} gave no uncertainty on the held-in samples: "
                         f"{(res.params.get('uncertainty_calibration') or {}).get('why', 'none')}")
    test = sample_operator(v[held], r[held], c[held], shape, params.get("operator", "bilinear"))
    pred = test.forward(res.image)
    sigma_n = float(res.params.get("sigma_n_m", 0.0))
    # a calibrated σ (recon.sigma_calibration) is already the predictive std: the noise is in it
    predictive = bool((res.params.get("uncertainty_calibration") or {}).get("applied"))
    sd = np.sqrt(test.forward(res.uncertainty_m) ** 2 + (0.0 if predictive else sigma_n ** 2))
    cov = coverage(test.values, pred, sd)
    err = pred - test.values
    what = f"every {every}th whole path" if kind == "paths" else f"every {every}th sample"
    return {"against": "held-out samples", "over": what, "kind": kind, "every": every, "n_groups": n_groups,
            "n_held": int(held.sum()), **cov, "mean_std_m": float(np.mean(sd)),
            "rms_error_m": float(np.sqrt(np.mean(err * err))), "sigma_n_m": sigma_n, **_bands(cov),
            "time_s": time.perf_counter() - t0}
