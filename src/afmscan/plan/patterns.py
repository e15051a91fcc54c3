"""Seeded sub-sampling patterns on a pixel grid: random pixels and μ-paths.

All functions work in pixel units (row 0 is the top scan line, columns run along the
fast scan axis) and return boolean masks; :func:`mupaths` also returns its segments.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from .._shared.validate import check_fraction, check_shape

__all__ = ["random_pixels", "mupaths", "mask_to_indices"]


def random_pixels(shape, fraction, seed=None):
    """Uniformly random pixels, without repetition, covering ``fraction`` of the grid.

    Parameters
    ----------
    shape : tuple of int
        ``(rows, cols)`` of the image grid, in pixels.
    fraction : float
        Sampled fraction in (0, 1]. The number of pixels is ``round(fraction * rows * cols)``
        (at least one).
    seed : int or numpy.random.Generator, optional
        Seed (or generator) for reproducible patterns.

    Returns
    -------
    mask : ndarray of bool, shape ``shape``
        True where a pixel is measured.

    Raises
    ------
    ValueError
        For a bad shape or a fraction outside (0, 1].

    References
    ----------
    .. [1] S. B. Andersson and L. Y. Pao, "Non-raster sampling in atomic force microscopy:
       a compressed sensing approach", Proc. American Control Conference, 2012.
    """
    h, w = check_shape(shape)
    f = check_fraction(fraction)
    rng = np.random.default_rng(seed)
    n = min(h * w, max(1, int(round(f * h * w))))
    mask = np.zeros(h * w, dtype=bool)
    mask[rng.choice(h * w, size=n, replace=False)] = True
    return mask.reshape(h, w)


def mupaths(shape, fraction, length_px, seed=None):
    """μ-paths: short horizontal segments at random places, not overlapping.

    ``round(fraction * rows * cols / length_px)`` segments of exactly ``length_px``
    pixels are laid along rows (the fast scan axis). Each segment's row is drawn at
    random among the rows with room left, and the segments within a row are placed
    uniformly among all non-overlapping arrangements (they may touch end to end).

    Parameters
    ----------
    shape : tuple of int
        ``(rows, cols)`` of the image grid, in pixels.
    fraction : float
        Target sampled fraction in (0, 1]. The fraction met is ``n_segments *
        length_px / (rows * cols)``, within half a segment of the target.
    length_px : int
        Length of each μ-path in pixels, ``1 <= length_px <= cols``. The AFM-CS
        experiments use 500 nm, i.e. 51 px on a 512 px, 5 µm scan.
    seed : int or numpy.random.Generator, optional
        Seed (or generator) for reproducible patterns.

    Returns
    -------
    mask : ndarray of bool, shape ``shape``
        True where a pixel is measured.
    segments : ndarray of int, shape (n_segments, 3)
        One row ``(row, col_start, length)`` per μ-path, sorted by row then column.

    Raises
    ------
    ValueError
        For a bad shape, a fraction outside (0, 1], a bad length, or a fraction that
        non-overlapping segments of this length cannot reach
        (``floor(cols / length_px) * length_px / cols`` is the most they cover).

    References
    ----------
    .. [1] S. B. Andersson and L. Y. Pao, "Non-raster sampling in atomic force microscopy:
       a compressed sensing approach", Proc. American Control Conference, 2012.
    .. [2] B. Maxwell and S. B. Andersson, "A compressed sensing measurement matrix for
       atomic force microscopy", Proc. American Control Conference, 2014.
    """
    h, w = check_shape(shape)
    f = check_fraction(fraction)
    if isinstance(length_px, (bool, np.bool_)) or int(length_px) != length_px:
        raise InputError(f"length_px must be an integer number of pixels, got {length_px!r}")
    L = int(length_px)
    if not (1 <= L <= w):
        raise InputError(f"length_px must be between 1 and the row length {w}, got {L}")
    per_row = w // L
    n_seg = max(1, int(round(f * h * w / L)))
    if n_seg > per_row * h:
        raise InputError(f"fraction {f:g} is out of reach for {L} px μ-paths on {h}x{w} "
                         f"(at most {per_row * h * L / (h * w):.3f} without overlap)")
    rng = np.random.default_rng(seed)
    # rows: n_seg distinct "slots" among rows x per_row (uniform over rows with room left)
    slots = rng.choice(h * per_row, size=n_seg, replace=False)
    counts = np.bincount(slots // per_row, minlength=h)
    segments = []
    mask = np.zeros((h, w), dtype=bool)
    for row in np.flatnonzero(counts):
        k = int(counts[row])
        free = w - k * L
        # stars and bars: k sorted draws from free + k positions -> non-overlapping starts
        pos = np.sort(rng.choice(free + k, size=k, replace=False))
        starts = pos + np.arange(k) * (L - 1)
        for s in starts:
            mask[row, s:s + L] = True
            segments.append((row, int(s), L))
    return mask, np.asarray(segments, dtype=np.int64).reshape(-1, 3)


def mask_to_indices(mask):
    """Row and column indices of the measured pixels of a mask, in row-major order.

    Parameters
    ----------
    mask : array_like of bool, shape (rows, cols)

    Returns
    -------
    rows, cols : ndarray of int
        Pixel indices with ``mask[rows, cols]`` all True.
    """
    mask = np.asarray(mask)
    if mask.ndim != 2 or mask.dtype != bool:
        raise InputError("mask must be a 2-D boolean array")
    return np.nonzero(mask)
