"""One entry point for every reconstructor: :func:`reconstruct` and the method table."""

from __future__ import annotations

from functools import partial

from .._shared.errors import InputError
from .baselines import biharmonic, linear
from .dct_bp import bp_dct
from .tv import bp_tv, tv_reconstruct

__all__ = ["METHODS", "DEFAULT_METHOD", "BASELINES", "reconstruct", "describe_methods", "get_method"]

#: name -> (function, fixed keyword arguments, one-line description)
METHODS = {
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
    "biharmonic": (biharmonic, {}, "baseline: scikit-image biharmonic inpainting"),
    "linear": (linear, {}, "baseline: linear interpolation on the Delaunay triangulation"),
}

#: Method used when none is named.
DEFAULT_METHOD = "wbp"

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


def reconstruct(values, rows, cols, shape, method=DEFAULT_METHOD, **params):
    """Rebuild a full image from sub-sampled heights.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights in metres.
    rows, cols : array_like, shape (n,)
        Where they were measured, in pixel units (row 0 is the top line). Fractional
        positions are rounded to the nearest pixel; samples on the same pixel are
        averaged.
    shape : tuple of int
        ``(rows, cols)`` of the output image.
    method : str
        One of :data:`METHODS` (default :data:`DEFAULT_METHOD`).
    **params
        Passed to the method's function (e.g. ``lam``, ``noise_m``, ``n_iter``).

    Returns
    -------
    ndarray of float64, shape ``shape``
        Heights in metres.

    Raises
    ------
    ValueError
        For an unknown method or bad samples (see :func:`afmscan.recon.operators.sample_set`).
    """
    return get_method(method)(values, rows, cols, shape, **params)
