"""One entry point for every reconstructor: :func:`reconstruct` and the method table."""

from __future__ import annotations

import time
from functools import partial


from .._shared.errors import InputError
from .auto import ReconResult, auto_reconstruct
from .baselines import biharmonic, linear
from .budget import check_recon_budget
from .dct_bp import bp_dct
from .gmrf import gmrf
from .thin_plate import thin_plate
from .tv import bp_tv, tv_reconstruct

__all__ = ["METHODS", "DEFAULT_METHOD", "BASELINES", "reconstruct", "describe_methods", "get_method",
           "ReconResult"]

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
    try:
        fn, fixed, _ = METHODS[method]
    except (KeyError, TypeError):
        raise InputError(f"unknown method {method!r}; use one of {', '.join(METHODS)}") from None
    return partial(fn, **fixed) if fixed else fn


def reconstruct(values, rows, cols, shape, method=DEFAULT_METHOD, *, return_info=False, path_offsets=False,
                **params):
    """Rebuild a full image from sub-sampled heights.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights in metres.
    rows, cols : array_like, shape (n,)
        Where they were measured, in pixel units (row 0 is the top line), fractional
        allowed, in acquisition order. The compressed-sensing methods and ``tps`` see the
        samples through a bilinear forward operator (``operator="nearest"`` rounds to the
        nearest pixel instead); the ``biharmonic`` baseline rounds (scikit-image works on
        pixels); ``linear`` triangulates the positions. Samples at the same position are
        merged (mean height).
    shape : tuple of int
        ``(rows, cols)`` of the output image.
    method : str
        One of :data:`METHODS` (default :data:`DEFAULT_METHOD`, ``"auto"``).
    return_info : bool
        Return a :class:`~afmscan.recon.auto.ReconResult` (image, chosen method, its
        parameters, held-out error) instead of the bare image. For fixed methods the
        held-out fields are NaN and ``candidates`` is empty; for ``"gmrf"`` ``params`` also
        holds the fitted hyper-parameters (:func:`afmscan.recon.gmrf.gmrf`'s info) and
        ``uncertainty_m`` the per-pixel posterior standard deviation.
    path_offsets : bool
        First estimate and remove a height offset and a slope per path (runs of samples along a
        row), jointly with the image (:func:`afmscan.recon.path_offsets.correct_path_offsets`,
        default options); the result's ``params["path_offsets"]`` holds its diagnostics.
    **params
        Passed to the method's function (e.g. ``lam``, ``noise_m``, ``n_iter``,
        ``operator``, ``seed`` for ``auto``).

    Returns
    -------
    ndarray of float64, shape ``shape``, or ReconResult
        Heights in metres.

    Raises
    ------
    ValueError
        For an unknown method or bad samples (see
        :func:`afmscan.recon.offgrid.sample_operator`).
    """
    fn = get_method(method)
    check_recon_budget(shape, method)
    if path_offsets:
        from .path_offsets import correct_path_offsets
        from dataclasses import replace

        po = correct_path_offsets(values, rows, cols, shape, method=method, **params)
        res = replace(po.recon, params={**po.recon.params, "path_offsets": po.summary()})
        return res if return_info else res.image
    if method == "auto":
        res = fn(values, rows, cols, shape, **params)
        return res if return_info else res.image
    t0 = time.perf_counter()
    if method == "gmrf":
        img, info = fn(values, rows, cols, shape, return_info=True, **params)
        if not return_info:
            return img
        fitted = {k: v for k, v in info.items() if k != "uncertainty_m"}
        return ReconResult(img, method, {**params, **fitted}, float("nan"), float("nan"), [],
                           {"kind": "none", "n_groups": 0, "n_held": 0, "seed": None},
                           params.get("operator", "bilinear"), time.perf_counter() - t0,
                           info["uncertainty_m"])
    img = fn(values, rows, cols, shape, **params)
    if not return_info:
        return img
    return ReconResult(img, method, {k: v for k, v in params.items()}, float("nan"), float("nan"),
                       [], {"kind": "none", "n_groups": 0, "n_held": 0, "seed": None},
                       params.get("operator", "bilinear") if method not in BASELINES else
                       ("nearest" if method == "biharmonic" else "positions"),
                       time.perf_counter() - t0)
