"""Linear operators of the reconstruction problems and the sample set they act on.

* :class:`Samples` — measured heights merged onto the pixel grid (sampling operator ``A``),
* :func:`dct2` / :func:`idct2` — orthonormal 2-D DCT-II (``D`` and ``D^T``, scipy.fft),
* :func:`gradient` / :func:`gradient_adjoint` — forward differences with Neumann
  boundaries (``∇`` and ``∇^T``),
* :func:`laplacian_eigenvalues` — the eigenvalues of ``∇^T ∇`` in the DCT-II basis, so
  ``(a I + b ∇^T ∇)^{-1}`` is one forward and one inverse DCT,
* :func:`frequency_weights` — DCT weights growing like the spatial frequency.

Positions are in pixel units: pixel ``(i, j)`` is centred on row ``i``, column ``j``.
Fractional positions are rounded to the nearest pixel and measurements that land on the
same pixel are averaged, so the sampling operator is a plain selection of distinct
pixels (``A A^T = I``), which every solver here relies on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import fft

from .._shared.errors import InputError
from .._shared.validate import check_shape

__all__ = ["Samples", "sample_set", "dct2", "idct2", "gradient", "gradient_adjoint",
           "laplacian_eigenvalues", "frequency_weights"]


@dataclass(frozen=True)
class Samples:
    """Measurements merged onto distinct pixels of a grid.

    Attributes
    ----------
    index : ndarray of int64
        Flat (row-major) pixel indices, sorted and distinct.
    values : ndarray of float64
        Mean of the measurements that fell on each pixel (metres for heights).
    counts : ndarray of int64
        How many measurements were averaged into each pixel.
    shape : tuple of int
        ``(rows, cols)`` of the grid.
    """

    index: np.ndarray
    values: np.ndarray
    counts: np.ndarray
    shape: tuple

    @property
    def rows(self):
        """Row index of each sampled pixel."""
        return self.index // self.shape[1]

    @property
    def cols(self):
        """Column index of each sampled pixel."""
        return self.index % self.shape[1]

    @property
    def is_complete(self):
        """True when every pixel of the grid was measured."""
        return self.index.size == self.shape[0] * self.shape[1]

    def mask(self):
        """Boolean mask of the sampled pixels, shape ``shape``."""
        m = np.zeros(self.shape[0] * self.shape[1], dtype=bool)
        m[self.index] = True
        return m.reshape(self.shape)

    def image(self, fill=0.0):
        """The samples on the grid, ``fill`` elsewhere (``A^T b`` for ``fill=0``)."""
        z = np.full(self.shape[0] * self.shape[1], fill, dtype=np.float64)
        z[self.index] = self.values
        return z.reshape(self.shape)

    def forward(self, x):
        """Apply the sampling operator: ``A x``, the grid image ``x`` at the samples."""
        return np.asarray(x).reshape(-1)[self.index]

    def adjoint(self, v):
        """Apply its adjoint: ``A^T v``, values ``v`` put on their pixels, zero elsewhere."""
        z = np.zeros(self.shape[0] * self.shape[1], dtype=np.result_type(v, np.float32))
        z[self.index] = v
        return z.reshape(self.shape)


def check_samples(values, rows, cols, shape):
    """Samples as flat float64 arrays ``(values, rows, cols)`` and the grid ``(h, w)``.

    Raises
    ------
    InputError
        For mismatched lengths, no samples, non-finite values or positions, or positions
        outside the grid.
    """
    h, w = check_shape(shape)
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    r = np.asarray(rows, dtype=np.float64).reshape(-1)
    c = np.asarray(cols, dtype=np.float64).reshape(-1)
    if not (v.size == r.size == c.size):
        raise InputError(f"values, rows and cols differ in length ({v.size}, {r.size}, {c.size})")
    if v.size == 0:
        raise InputError("no samples given")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{int(np.count_nonzero(~np.isfinite(v)))} sample values are NaN or infinite")
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(c))):
        raise InputError("sample positions must be finite")
    # a position belongs to the pixel it rounds to: up to half a pixel beyond the outer
    # pixel centres is still inside the image (a stage at pixel 0 reads a little negative)
    bad = (r < -0.5) | (r >= h - 0.5) | (c < -0.5) | (c >= w - 0.5)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(f"{int(bad.sum())} sample positions lie outside the {h}x{w} grid "
                         f"(first: row {r[k]:g}, col {c[k]:g})")
    return v, r, c, (h, w)


def sample_set(values, rows, cols, shape):
    """Merge measurements at (possibly fractional) pixel positions onto the grid.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured values (heights in metres). Must be finite.
    rows, cols : array_like, shape (n,)
        Positions in pixel units, integer or fractional (pixel centres at integers);
        ``-0.5 <= rows < shape[0] - 0.5`` and ``-0.5 <= cols < shape[1] - 0.5``, i.e.
        anywhere on the grid's pixels. Fractional positions are rounded to the nearest
        pixel (halves round up).
    shape : tuple of int
        ``(rows, cols)`` of the output grid.

    Returns
    -------
    Samples
        Distinct pixels with the mean of the values that fell on each.

    Raises
    ------
    ValueError
        For mismatched lengths, no samples, non-finite values or positions, or
        positions outside the grid.
    """
    v, r, c, (h, w) = check_samples(values, rows, cols, shape)
    ri = np.floor(r + 0.5).astype(np.int64)
    ci = np.floor(c + 0.5).astype(np.int64)
    flat = ri * w + ci
    index, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    if index.size == flat.size:
        order = np.argsort(flat, kind="stable")
        merged = v[order]
    else:
        merged = np.bincount(inverse, weights=v, minlength=index.size) / counts
    return Samples(index=index.astype(np.int64), values=merged.astype(np.float64),
                   counts=counts.astype(np.int64), shape=(h, w))


def dct2(x):
    """Orthonormal 2-D DCT-II (scipy.fft, one thread): the analysis operator ``D``."""
    return fft.dctn(x, type=2, norm="ortho", workers=1)


def idct2(c):
    """Inverse of :func:`dct2` (and its adjoint, the transform being orthonormal): ``D^T``."""
    return fft.idctn(c, type=2, norm="ortho", workers=1)


def gradient(x, direction="both"):
    """Forward differences with Neumann boundaries (last difference zero).

    Parameters
    ----------
    x : ndarray, shape (rows, cols)
    direction : {"both", "vertical"}
        ``"both"``: down the columns and along the rows; ``"vertical"``: down the
        columns only (between consecutive scan lines).

    Returns
    -------
    tuple of ndarray
        ``(gy, gx)`` or ``(gy,)``, each shaped like ``x``: ``gy[i] = x[i+1] - x[i]``,
        ``gx[:, j] = x[:, j+1] - x[:, j]``.
    """
    gy = np.zeros_like(x)
    np.subtract(x[1:], x[:-1], out=gy[:-1])
    if direction == "vertical":
        return (gy,)
    if direction != "both":
        raise InputError(f"direction must be 'both' or 'vertical', got {direction!r}")
    gx = np.zeros_like(x)
    np.subtract(x[:, 1:], x[:, :-1], out=gx[:, :-1])
    return gy, gx


def gradient_adjoint(g, out=None):
    """Adjoint of :func:`gradient` (minus the divergence), for ``(gy,)`` or ``(gy, gx)``.

    Parameters
    ----------
    g : tuple of ndarray
        As returned by :func:`gradient`; the last row of ``gy`` (last column of ``gx``)
        is ignored, as ``gradient`` never fills it.
    out : ndarray, optional
        Array to write the result to.

    Returns
    -------
    ndarray
        ``∇^T g``, shaped like each component.
    """
    gy = g[0]
    if out is None:
        out = np.zeros_like(gy)
    else:
        out[...] = 0
    out[:-1] -= gy[:-1]
    out[1:] += gy[:-1]
    if len(g) > 1:
        gx = g[1]
        out[:, :-1] -= gx[:, :-1]
        out[:, 1:] += gx[:, :-1]
    return out


def laplacian_eigenvalues(shape, direction="both", dtype=np.float64):
    """Eigenvalues of ``∇^T ∇`` (Neumann Laplacian) in the orthonormal DCT-II basis.

    Parameters
    ----------
    shape : tuple of int
    direction : {"both", "vertical"}
        Which differences :func:`gradient` takes.
    dtype : numpy dtype

    Returns
    -------
    ndarray, shape ``shape``
        ``4 sin²(π k / 2H) + 4 sin²(π l / 2W)`` (the second term only for ``"both"``),
        so that ``dct2(gradient_adjoint(gradient(x))) == eig * dct2(x)``.
    """
    h, w = (int(s) for s in shape)
    ey = 4.0 * np.sin(np.pi * np.arange(h) / (2.0 * h)) ** 2
    if direction == "vertical":
        return np.repeat(ey[:, None], w, axis=1).astype(dtype)
    if direction != "both":
        raise InputError(f"direction must be 'both' or 'vertical', got {direction!r}")
    ex = 4.0 * np.sin(np.pi * np.arange(w) / (2.0 * w)) ** 2
    return (ey[:, None] + ex[None, :]).astype(dtype)


def frequency_weights(shape, kind="frequency", dtype=np.float64):
    """Per-coefficient weights of the DCT ℓ1 norm.

    Parameters
    ----------
    shape : tuple of int
    kind : {"frequency", "uniform"}
        ``"uniform"``: all ones (plain basis pursuit). ``"frequency"``:
        ``sqrt(sin²(π k / 2H) + sin²(π l / 2W))``, proportional to the spatial frequency
        at low frequencies, between 0 and √2, about 1 on average; i.e. the reciprocal of
        the expected coefficient magnitude of an image with a 1/f amplitude spectrum,
        the usual choice of weighted ℓ1 minimisation.
        The DC coefficient (the mean height) always has weight 0: it is not penalised.
    dtype : numpy dtype

    Returns
    -------
    ndarray, shape ``shape``

    References
    ----------
    .. [1] E. J. Candès, M. B. Wakin and S. P. Boyd, "Enhancing sparsity by reweighted
       ℓ1 minimization", J. Fourier Anal. Appl. 14, 877-905, 2008.
    """
    if kind == "uniform":
        w = np.ones(tuple(int(s) for s in shape), dtype=dtype)
    elif kind == "frequency":
        w = np.sqrt(laplacian_eigenvalues(shape, "both") / 4.0).astype(dtype)
    else:
        raise InputError(f"weights must be 'frequency' or 'uniform', got {kind!r}")
    w[0, 0] = 0.0
    return w
