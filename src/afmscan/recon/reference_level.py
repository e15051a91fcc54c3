"""Levelling of measured heights before scoring, as the NPXY100A authors did (issue 26, item 3).

* :func:`level_reference_raster` — the 1 Hz reference raster: each line detrended, then pinned
  so that two flat columns sit at zero;
* :func:`reference_mupaths` — the μ-path samples: a global log-creep detrend over time, then
  each μ-path referenced to its own maximum (its flat top at 0).

Pure functions on arrays; heights in metres, times in seconds.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError

__all__ = ["level_reference_raster", "reference_mupaths", "detrend_lines"]


def _check_image(img, name):
    z = np.asarray(img, dtype=np.float64)
    if z.ndim != 2 or min(z.shape) < 2:
        raise InputError(f"{name} must be a 2-D image of at least 2 x 2 pixels, got shape {z.shape}")
    if not np.all(np.isfinite(z)):
        raise InputError(f"{name} must be finite")
    return z


def detrend_lines(img):
    """Subtract from each row (raster line) its least-squares straight line.

    Parameters
    ----------
    img : array_like, shape (rows, cols)
        Heights, metres.

    Returns
    -------
    ndarray
        The detrended heights, metres (each row has zero mean and zero slope).

    Examples
    --------
    >>> z = np.arange(3)[:, None] * 1e-9 + np.arange(4)[None, :] * 2e-9
    >>> bool(np.allclose(detrend_lines(z), 0, atol=1e-24))
    True
    """
    z = _check_image(img, "img")
    x = np.arange(z.shape[1]) - (z.shape[1] - 1) / 2
    slope = z @ x / (x @ x)
    return z - z.mean(axis=1, keepdims=True) - slope[:, None] * x[None, :]


def _flat_columns(z):
    """The column in each half most often on the flat top (above the mid-level between the
    2nd and 98th percentiles of the detrended image)."""
    lo, hi = np.percentile(z, [2, 98])
    top = (z > (lo + hi) / 2).mean(axis=0)
    half = z.shape[1] // 2
    return int(np.argmax(top[:half])), half + int(np.argmax(top[half:]))


def level_reference_raster(img, flat_columns=None):
    """Level a reference raster: per-line linear detrend, then pin two flat columns at zero.

    The pin subtracts from each line the straight line through its values at the two flat
    columns, so both columns are exactly 0 on every line; the pin sets each line's offset and
    slope, and the preceding detrend matters only for choosing the columns.

    Parameters
    ----------
    img : array_like, shape (rows, cols)
        Raster heights, metres (trace lines as rows).
    flat_columns : (int, int), optional
        The two columns to pin. Default: chosen automatically after the detrend, one in each
        half, as the column whose pixels are most often on the flat top (above the mid-level
        between the 2nd and 98th percentiles of the image).

    Returns
    -------
    levelled : ndarray, shape (rows, cols)
        Heights, metres.
    flat_columns : (int, int)
        The columns pinned.

    Examples
    --------
    >>> z = np.zeros((4, 8)); z[:, 3] = -20e-9               # one groove on a flat top
    >>> tilted = z + np.arange(8) * 1e-9 + np.arange(4)[:, None] * 3e-9
    >>> lev, cols = level_reference_raster(tilted)
    >>> cols, bool(np.allclose(lev, z, atol=1e-22))
    ((0, 4), True)

    References
    ----------
    The scoring protocol of the NPXY100A CS-20NG runs (issue 26, item 3; the calibration
    data's ``scoring.reference``).
    """
    z = _check_image(img, "img")
    if flat_columns is None:
        c1, c2 = _flat_columns(detrend_lines(z))
    else:
        c1, c2 = (int(c) for c in flat_columns)
        if not (0 <= c1 < z.shape[1] and 0 <= c2 < z.shape[1] and c1 != c2):
            raise InputError(f"flat_columns must be two different columns in 0..{z.shape[1] - 1}, "
                             f"got {flat_columns!r}")
    j = np.arange(z.shape[1])
    slope = (z[:, c2] - z[:, c1]) / (c2 - c1)
    pin = z[:, c1][:, None] + slope[:, None] * (j[None, :] - c1)
    return z - pin + 0.0, (c1, c2)


def _log_fit(h, t, t0):
    """Least-squares ``a + b log(t + t0)`` of ``h``; returns the fitted values and the residual norm."""
    g = np.log(t + t0)
    A = np.column_stack([np.ones_like(g), g])
    coef, *_ = np.linalg.lstsq(A, h, rcond=None)
    fit = A @ coef
    return fit, float(np.sum((h - fit) ** 2))


def reference_mupaths(heights_m, t_s, path_id, *, creep_detrend=True, t0_s=None, n_t0=40):
    """Reference μ-path samples: global log-creep detrend, then each path to its own maximum.

    Parameters
    ----------
    heights_m : array_like, shape (n,)
        The measured heights (``u_z``), one per sample, metres.
    t_s : array_like, shape (n,)
        Time of each sample since the start of the run, seconds (``t + t0 > 0``).
    path_id : array_like of int, shape (n,)
        The μ-path each sample belongs to.
    creep_detrend : bool
        Fit ``a + b log(t + t0)`` to all samples over time and subtract it (the piezo tube's
        creep after the approach).
    t0_s : float, optional
        The creep's time offset, seconds. Default: the best least-squares fit among ``n_t0``
        log-spaced values from the smallest time step to the run's span.

    Returns
    -------
    ndarray, shape (n,)
        Heights, metres, with each path's maximum at 0.

    Examples
    --------
    >>> t = np.arange(6.0); path = np.array([0, 0, 0, 1, 1, 1])
    >>> h = np.array([1., 2., 3., 7., 8., 9.]) * 1e-9
    >>> reference_mupaths(h, t, path, creep_detrend=False) * 1e9
    array([-2., -1.,  0., -2., -1.,  0.])

    References
    ----------
    The scoring protocol of the NPXY100A CS-20NG runs (issue 26, item 3; the calibration
    data's ``scoring.cs_image``).
    """
    h = np.asarray(heights_m, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    p = np.asarray(path_id)
    if h.ndim != 1 or t.shape != h.shape or p.shape != h.shape or h.size == 0:
        raise InputError(f"heights_m, t_s and path_id must be 1-D of the same length, got "
                         f"{h.shape}, {t.shape}, {p.shape}")
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(t))):
        raise InputError("heights_m and t_s must be finite")
    if not np.issubdtype(p.dtype, np.integer):
        raise InputError(f"path_id must be integers, got {p.dtype}")
    out = h.copy()
    if creep_detrend and h.size >= 3:
        if t0_s is None:
            steps = np.diff(np.unique(t))
            lo = max(float(steps.min()) if steps.size else 1.0, 1e-9) - min(float(t.min()), 0.0)
            hi = max(float(np.ptp(t)), 2 * lo)
            cands = np.geomspace(lo, hi, n_t0)
        else:
            cands = [float(t0_s)]
        if np.min(t) + min(cands) <= 0:
            raise InputError(f"t_s + t0_s must be positive (min t_s {np.min(t)!r}, t0_s {min(cands)!r})")
        fit, _ = min((_log_fit(h, t, t0) for t0 in cands), key=lambda r: r[1])
        out = h - fit
    _, inv = np.unique(p, return_inverse=True)
    top = np.full(inv.max() + 1, -np.inf)
    np.maximum.at(top, inv, out)
    return out - top[inv] + 0.0
