"""The method table and the dispatch of one reconstruction method (no per-path corrections).

:func:`afmscan.recon.api.reconstruct` is the public entry point; it adds the per-path offsets of
:mod:`afmscan.recon.path_offsets`, which itself reconstructs through :func:`reconstruct_method`
(so neither imports the other's caller).
"""

from __future__ import annotations

import time
from dataclasses import replace
from functools import partial

import numpy as np

from .auto import CANDIDATES, ReconResult, auto_reconstruct
from .baselines import biharmonic, linear
from .budget import check_recon_budget
from .dct_bp import bp_dct
from .gmrf import gmrf
from .sigma_calibration import REFIT_TOL, calibrate_sigma
from .thin_plate import thin_plate
from .tv import bp_tv, tv_reconstruct
from .._shared.validate import check_choice

__all__ = ["METHODS", "DEFAULT_METHOD", "BASELINES", "describe_methods", "get_method", "reconstruct_method",
           "borrowed_uncertainty"]

#: name -> (function, fixed keyword arguments, one-line description)
METHODS = {
    "auto": (auto_reconstruct, {},
             "self-tuning: thin plate, weighted DCT, DCT+TV and blends scored on held-out "
             "samples, the best refitted on all"),
    "tps": (thin_plate, {}, "thin-plate (biharmonic) spline, DCT-preconditioned CG, coarse to fine"),
    "bp": (bp_dct, {"weights": "uniform"},
           "basis pursuit denoising, 2-D DCT, uniform weights (FISTA + continuation)"),
    "wbp": (bp_dct, {"weights": "frequency"},
            "basis pursuit denoising, 2-D DCT, frequency-weighted l1 (FISTA + continuation)"),
    "tv": (tv_reconstruct, {"mode": "isotropic"}, "isotropic total variation (ADMM)"),
    "vtv": (tv_reconstruct, {"mode": "vertical"}, "vertical-only total variation (ADMM)"),
    "bp-tv": (bp_tv, {"mode": "isotropic"},
              "weighted DCT l1 + isotropic total variation (ADMM)"),
    "bp-vtv": (bp_tv, {"mode": "vertical"},
               "weighted DCT l1 + vertical total variation (ADMM)"),
    "gmrf": (gmrf, {}, "Matérn (SPDE) Gaussian Markov random field: posterior mean and per-pixel "
                       "posterior std, range and noise by marginal likelihood"),
    "biharmonic": (biharmonic, {}, "baseline: scikit-image biharmonic inpainting"),
    "linear": (linear, {}, "baseline: linear interpolation on the Delaunay triangulation"),
}

#: Method used when none is named.
DEFAULT_METHOD = "auto"

#: The methods that are baselines rather than compressed sensing.
BASELINES = ("biharmonic", "linear")


def describe_methods():
    """``{name: description}`` for every method, in table order."""
    return {k: v[2] for k, v in METHODS.items()}


def get_method(method):
    """The reconstruction function for ``method`` with its fixed options bound.

    Raises
    ------
    ValueError
        For an unknown method name, listing the known ones.
    """
    fn, fixed, _ = METHODS[check_choice("method", method, METHODS)]
    return partial(fn, **fixed) if fixed else fn


def reconstruct_method(values, rows, cols, shape, method=DEFAULT_METHOD, *, return_info=False, **params):
    """One method of :data:`METHODS` on the samples as given: :func:`afmscan.recon.api.reconstruct`
    without ``path_offsets`` (its parameters and result).

    Examples
    --------
    >>> import numpy as np
    >>> rows, cols = np.nonzero(np.ones((8, 8)))
    >>> img = reconstruct_method(np.full(rows.size, 2e-9), rows, cols, (8, 8), "linear")
    >>> bool(np.allclose(img, 2e-9))
    True
    """
    fn = get_method(method)
    check_recon_budget(shape, method)
    if method == "auto":
        res = fn(values, rows, cols, shape, **params)
        return res if return_info else res.image
    t0 = time.perf_counter()
    if method == "gmrf":
        calibrate = params.pop("calibrate_sigma", True)
        img, info = fn(values, rows, cols, shape, return_info=True, **params)
        if not return_info:
            return img
        fitted = {k: v for k, v in info.items() if k != "uncertainty_m"}
        sd = info["uncertainty_m"]
        if calibrate and info.get("n_samples", 0) > 0 and info.get("fit", {}).get("kind") != "none":
            # σ rescaled by held-out paths (recon.sigma_calibration): the GMRF's mean refitted
            # on the rest with the fitted range and smoothing, no draws
            fixed = {**params, "range_px": info["range_px"], "smoothing": info["smoothing"], "n_samples": 0,
                     "tol": REFIT_TOL}
            sd, fitted["uncertainty_calibration"] = calibrate_sigma(
                values, rows, cols, shape, img, sd, lambda v, r, c: fn(v, r, c, shape, **fixed),
                sigma_n_m=info["sigma_n_m"], operator=params.get("operator", "bilinear"))
            fitted["uncertainty_raw_mean_m"] = float(np.mean(info["uncertainty_m"]))
        return ReconResult(img, method, {**params, **fitted}, float("nan"), float("nan"), [],
                           {"kind": "none", "n_groups": 0, "n_held": 0, "seed": None},
                           params.get("operator", "bilinear"), time.perf_counter() - t0, sd)
    img = fn(values, rows, cols, shape, **params)
    if not return_info:
        return img
    return ReconResult(img, method, {k: v for k, v in params.items()}, float("nan"), float("nan"),
                       [], {"kind": "none", "n_groups": 0, "n_held": 0, "seed": None},
                       params.get("operator", "bilinear") if method not in BASELINES else
                       ("nearest" if method == "biharmonic" else "positions"),
                       time.perf_counter() - t0)


def borrowed_uncertainty(values, rows, cols, shape, res, method, params=None):
    """``res`` (a :class:`ReconResult` of ``method`` without a σ of its own) with a σ map: the GMRF
    posterior std of the same samples as its shape, calibrated on ``method``'s own held-out
    residuals (:func:`afmscan.recon.sigma_calibration.calibrate_sigma`, ``method`` refitted on
    the rest with ``params``).

    It costs a GMRF fit with its draws and one more run of ``method``. ``params`` gets
    ``uncertainty_calibration`` (with ``shape_from="gmrf"`` and ``refit``, what was refitted: for
    ``auto`` its chosen family alone when that is one of :data:`.auto.CANDIDATES`); a result
    that has a σ already comes back unchanged.

    Examples
    --------
    >>> import numpy as np
    >>> from afmscan.recon.gmrf import range_to_kappa, sample_prior
    >>> z = sample_prior((48, 48), range_to_kappa(12.0), 1.0, seed=0)
    >>> r, c = np.nonzero(np.random.default_rng(0).random(z.shape) < 0.25)
    >>> res = reconstruct_method(z[r, c], r, c, z.shape, "tps", return_info=True)
    >>> out = borrowed_uncertainty(z[r, c], r, c, z.shape, res, "tps")
    >>> out.uncertainty_m.shape, out.params["uncertainty_calibration"]["shape_from"]
    ((48, 48), 'gmrf')
    """
    if res.uncertainty_m is not None:
        return res
    params = dict(params or {})
    if method == "auto" and res.method in CANDIDATES:
        # the refits keep auto's choice of family: a free choice on each subset (a blend here, the
        # spline there) calibrated the σ on another candidate's residuals (CS-20NG, 512² μ-paths:
        # 0.51 / 0.80 on held-out paths instead of the spline's own 0.64 / 0.90)
        params["candidates"] = (res.method,)
    t0 = time.perf_counter()
    op = res.operator if res.operator in ("bilinear", "nearest") else "bilinear"
    _, g = gmrf(values, rows, cols, shape, return_info=True, operator=op)
    sd, cal = calibrate_sigma(values, rows, cols, shape, res.image, g["uncertainty_m"],
                              lambda v, r, c: reconstruct_method(v, r, c, shape, method, **params),
                              sigma_n_m=g["sigma_n_m"], operator=op)
    cal = {**cal, "shape_from": "gmrf", "refit": method + (f" (candidates {res.method})" if "candidates" in params
                                                             and method == "auto" else ""),
           "gmrf_range_px": g["range_px"], "gmrf_sigma_n_m": g["sigma_n_m"],
           "total_time_s": time.perf_counter() - t0}
    return replace(res, params={**res.params, "uncertainty_calibration": cal},
                   uncertainty_m=sd if cal["applied"] else None)
