"""Levelling of raw AFM height maps, as Gwyddion users expect.

Raw heights carry the sample tilt and a line-to-line offset from the slow-axis drift;
they are always levelled before display or comparison: a least-squares plane is
subtracted, then every scan line is shifted to zero median ("Align rows: median").
"""

from __future__ import annotations

import warnings

import numpy as np

from .._shared.errors import InputError
from .._shared.validate import check_choice

__all__ = ["level_plane", "align_rows_median", "level", "LEVELLING", "apply_levelling"]


def _check(z):
    z = np.asarray(z, dtype=np.float64)
    if z.ndim != 2 or min(z.shape) < 2:
        raise InputError(f"a height map must be 2-D and at least 2x2, got shape {z.shape}")
    if not np.any(np.isfinite(z)):
        raise InputError("the height map has no finite values")
    return z


def level_plane(z):
    """Subtract the least-squares plane ``a + b col + c row`` from a height map.

    Parameters
    ----------
    z : array_like, shape (rows, cols)
        Heights in metres. NaN pixels are ignored in the fit and stay NaN.

    Returns
    -------
    ndarray of float64, shape (rows, cols)
        Heights minus the fitted plane (mean of the finite pixels zero).

    References
    ----------
    .. [1] Gwyddion user guide, "Plane Level" (Data Process > Level > Plane Level).
    """
    z = _check(z)
    h, w = z.shape
    rr, cc = np.mgrid[0:h, 0:w]
    ok = np.isfinite(z)
    # centred coordinates for a well conditioned fit
    a = np.column_stack([np.ones(ok.sum()), cc[ok] - (w - 1) / 2.0, rr[ok] - (h - 1) / 2.0])
    coef, *_ = np.linalg.lstsq(a, z[ok], rcond=None)
    plane = coef[0] + coef[1] * (cc - (w - 1) / 2.0) + coef[2] * (rr - (h - 1) / 2.0)
    return z - plane


def align_rows_median(z):
    """Shift every row (scan line) so that its median height is zero.

    Parameters
    ----------
    z : array_like, shape (rows, cols)
        Heights in metres; NaN pixels are ignored (a row of NaN stays NaN).

    Returns
    -------
    ndarray of float64, shape (rows, cols)

    References
    ----------
    .. [1] Gwyddion user guide, "Align Rows", method "Median"
       (Data Process > Correct Data > Align Rows).
    """
    z = _check(z)
    if np.all(np.isfinite(z)):
        med = np.median(z, axis=1, keepdims=True)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # all-NaN rows
            med = np.nanmedian(np.where(np.isfinite(z), z, np.nan), axis=1, keepdims=True)
        med = np.where(np.isfinite(med), med, 0.0)
    return z - med


def level(z):
    """Level a raw height map: plane fit, then median-of-rows alignment.

    Parameters
    ----------
    z : array_like, shape (rows, cols)
        Raw heights in metres.

    Returns
    -------
    ndarray of float64, shape (rows, cols)
        Levelled heights in metres (each row has zero median).
    """
    return align_rows_median(level_plane(z))


def _mean_removed(z):
    z = _check(z)
    return z - np.mean(z)


def _untouched(z):
    return _check(z).copy()


#: The one levelling table, one meaning per name, for every command and library call that levels
#: (``afmscan image``/``compare --level``, ``afmscan convert --level``, ``Specimen.levelled``):
#: ``"none"`` leaves the heights as read, ``"mean"`` removes only their mean, ``"plane"`` the
#: least-squares plane, ``"plane+rows"`` the plane then each row's median (Gwyddion's "Align rows").
LEVELLING = {
    "plane": level_plane,
    "plane+rows": level,
    "mean": _mean_removed,
    "none": _untouched,
}


def apply_levelling(z, how):
    """``z`` (float64 copy) levelled by the entry ``how`` of :data:`LEVELLING`.

    Examples
    --------
    >>> z = np.add.outer(np.arange(3.0), np.arange(4.0))
    >>> bool(np.allclose(apply_levelling(z, "plane"), 0))
    True
    >>> bool(np.array_equal(apply_levelling(z, "none"), z))
    True
    >>> float(apply_levelling(z, "mean").mean())
    0.0
    """
    return LEVELLING[check_choice("levelling", how, LEVELLING)](z)
