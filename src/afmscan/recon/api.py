"""One entry point for every reconstructor: :func:`reconstruct` (the method table is :mod:`.methods`)."""

from __future__ import annotations

from dataclasses import replace

from .auto import ReconResult
from .budget import check_recon_budget
from .methods import (BASELINES, DEFAULT_METHOD, METHODS, borrowed_uncertainty, describe_methods, get_method,
                      reconstruct_method)
from .path_offsets import correct_path_offsets

__all__ = ["METHODS", "DEFAULT_METHOD", "BASELINES", "reconstruct", "describe_methods", "get_method",
           "ReconResult"]


def reconstruct(values, rows, cols, shape, method=DEFAULT_METHOD, *, return_info=False, path_offsets=False,
                uncertainty=False, **params):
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
    uncertainty : bool
        With ``return_info``, give a method without a σ of its own one
        (:func:`afmscan.recon.methods.borrowed_uncertainty`: the GMRF posterior std's shape,
        calibrated on the method's held-out residuals; about a GMRF fit and one more run of the
        method). ``gmrf``'s own σ is always there (calibrated the same way,
        ``calibrate_sigma=False`` for the raw posterior std). Not with ``path_offsets``.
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
    if path_offsets:
        get_method(method)                   # an unknown method or a shape over budget is refused first
        check_recon_budget(shape, method)
        po = correct_path_offsets(values, rows, cols, shape, method=method, **params)
        res = replace(po.recon, params={**po.recon.params, "path_offsets": po.summary()})
        if uncertainty and res.uncertainty_m is None:
            res = replace(res, params={**res.params, "uncertainty_calibration": {
                "applied": False, "why": "no borrowed uncertainty with path_offsets"}})
        return res if return_info else res.image
    res = reconstruct_method(values, rows, cols, shape, method, return_info=return_info, **params)
    if uncertainty and return_info:
        res = borrowed_uncertainty(values, rows, cols, shape, res, method, params)
    return res
