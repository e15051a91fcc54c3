"""Baselines a user would try first: biharmonic inpainting and linear interpolation."""

from __future__ import annotations

import numpy as np

from .operators import sample_set
from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

__all__ = ["biharmonic", "linear"]


def biharmonic(values, rows, cols, shape):
    """Fill the unmeasured pixels by biharmonic inpainting (scikit-image).

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights in metres.
    rows, cols : array_like, shape (n,)
        Positions in pixel units (rounded to the nearest pixel, duplicates averaged).
    shape : tuple of int
        ``(rows, cols)`` of the output image.

    Returns
    -------
    ndarray of float64, shape ``shape``
        Measured pixels unchanged, the others from ``skimage.restoration.inpaint_biharmonic``.

    References
    ----------
    .. [1] S. B. Damelin and N. S. Hoang, "On surface completion and image inpainting by
       biharmonic functions: numerical aspects", Int. J. Math. Math. Sci., 2018.
    """
    from skimage.restoration import inpaint_biharmonic  # scikit-image: ~0.5 s of import, only for this baseline

    s = sample_set(values, rows, cols, shape)
    if s.is_complete:
        return s.image()
    offset = float(np.mean(s.values))
    img = s.image(fill=0.0)
    img.reshape(-1)[s.index] -= offset
    out = inpaint_biharmonic(img, ~s.mask())
    return np.asarray(out, dtype=np.float64) + offset


def linear(values, rows, cols, shape):
    """Piecewise-linear interpolation on the Delaunay triangulation of the samples.

    Pixels outside the convex hull of the samples take the nearest sample's value.

    Parameters
    ----------
    values, rows, cols, shape
        As in :func:`biharmonic`. Positions are used as given (fractional allowed) for
        the triangulation; duplicates on a pixel are averaged first.

    Returns
    -------
    ndarray of float64, shape ``shape``

    References
    ----------
    .. [1] scipy.interpolate.LinearNDInterpolator (Qhull Delaunay triangulation).
    """
    s = sample_set(values, rows, cols, shape)
    if s.is_complete:
        return s.image()
    pts = np.column_stack([s.rows, s.cols]).astype(np.float64)
    h, w = s.shape
    rr, cc = np.mgrid[0:h, 0:w]
    grid = np.column_stack([rr.ravel(), cc.ravel()]).astype(np.float64)
    try:
        out = LinearNDInterpolator(pts, s.values)(grid)
    except Exception:  # degenerate (collinear) sample sets: Qhull cannot triangulate
        out = np.full(h * w, np.nan)
    holes = ~np.isfinite(out)
    if holes.any():
        out[holes] = NearestNDInterpolator(pts, s.values)(grid[holes])
    return out.reshape(h, w)
