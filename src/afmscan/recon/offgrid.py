"""The off-grid sampling operator: heights measured between pixel centres.

A real stage (and the simulated one) never lands on pixel centres: the measured positions
are fractional. :class:`SampleOperator` is the forward operator ``A`` of the
reconstruction problems for such data. With ``operator="bilinear"`` (the default) a sample
at ``(r, c)`` is the bilinear interpolation of the four pixels around it, so ``A`` is a
sparse ``n x (H W)`` matrix with non-negative weights summing to 1 in every row; with
``operator="nearest"`` the position is rounded to the nearest pixel (the old behaviour,
kept for comparison): ``A`` is then a selection of distinct pixels.

Rules for the samples (checked by :func:`sample_operator`, one-line ``ValueError``
otherwise):

* heights and positions must be finite, ``values``, ``rows``, ``cols`` the same length;
* positions lie on the grid's pixels: ``-0.5 <= rows < H - 0.5``, ``-0.5 <= cols < W - 0.5``
  (pixel ``(i, j)`` is centred on row ``i``, column ``j``). Within half a pixel of the
  border the interpolation uses the border pixel (constant extension);
* **duplicates**: samples whose positions agree to ``DUPLICATE_TOL_PX`` (for
  ``"nearest"``: that round to the same pixel) are merged into one sample with the mean
  of their heights, whatever their heights are (a repeated measurement of a noisy height
  is an estimate of the same height).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse

from .._shared.errors import InputError
from .operators import check_samples

__all__ = ["SampleOperator", "sample_operator", "OPERATORS", "DUPLICATE_TOL_PX"]

#: Forward operators: bilinear interpolation (off-grid) or rounding to the nearest pixel.
OPERATORS = ("bilinear", "nearest")

#: Positions closer than this (pixels, on both axes) are the same position.
DUPLICATE_TOL_PX = 1e-6


def _merge(v, keys):
    """Group equal keys (rows of an int array); mean value per group, first-seen order kept."""
    _, first, inverse, counts = np.unique(keys, axis=0, return_index=True, return_inverse=True,
                                          return_counts=True)
    inverse = inverse.reshape(-1)
    if first.size == v.size:
        return np.arange(v.size), v, np.ones(v.size, np.int64)
    order = np.argsort(first, kind="stable")         # groups in order of first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    g = rank[inverse]
    vals = np.bincount(g, weights=v, minlength=order.size) / np.bincount(g, minlength=order.size)
    return first[order], vals, counts[order]


def _axis_weights(p, n):
    """Lower neighbour, upper neighbour and the upper weight of positions ``p`` on ``n`` pixels."""
    p0 = np.floor(p)
    f = p - p0
    i0 = p0.astype(np.int64)
    i1 = i0 + 1
    lo = i0 < 0
    hi = i1 > n - 1
    i0 = np.clip(i0, 0, n - 1)
    i1 = np.clip(i1, 0, n - 1)
    f = np.where(lo | hi, np.where(lo, 1.0, 0.0), f)   # constant extension at the borders
    return i0, i1, f


@dataclass(frozen=True)
class SampleOperator:
    """Measured heights and the linear operator ``A`` that predicts them from an image.

    Attributes
    ----------
    values : ndarray of float64, shape (n,)
        Heights (metres), after merging duplicates.
    rows, cols : ndarray of float64, shape (n,)
        Positions in pixel units (as measured; for ``"nearest"`` the rounded pixel).
    counts : ndarray of int64, shape (n,)
        How many measurements were merged into each sample.
    shape : tuple of int
        ``(H, W)`` of the image grid.
    operator : str
        ``"bilinear"`` or ``"nearest"``.
    matrix : scipy.sparse.csr_matrix, shape (n, H W)
        ``A``: row ``k`` holds the interpolation weights of sample ``k`` (row-major
        pixels).
    index : ndarray of int64 or None
        Flat pixel index of each sample when :attr:`on_grid`, else None.
    """

    values: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    counts: np.ndarray
    shape: tuple
    operator: str
    matrix: sparse.csr_matrix = field(repr=False)
    _t: sparse.csc_matrix = field(repr=False, default=None)
    index: np.ndarray = field(repr=False, default=None)
    _typed: dict = field(repr=False, default_factory=dict, compare=False)

    @property
    def n(self):
        """Number of (merged) samples."""
        return int(self.values.size)

    @property
    def on_grid(self):
        """True when ``A`` selects distinct pixels with weight 1 (``A A^T = I``)."""
        return self.index is not None

    @property
    def is_complete(self):
        """True when every pixel was measured at its centre (nothing to reconstruct)."""
        return self.on_grid and self.n == self.shape[0] * self.shape[1]

    def _pair(self, dtype):
        """``(A, A^T)`` for vectors of ``dtype``: float32 vectors get float32 copies (scipy
        would multiply them in float64 with a float64 matrix: 3x slower at 512²); ``A^T`` is
        the CSC view of ``A`` (its product scatters over the samples instead of looping over
        every pixel: 3x faster than a CSR transpose)."""
        if dtype != np.float32:
            return self.matrix, self._t
        if "f32" not in self._typed:
            m = self.matrix.astype(np.float32)
            self._typed["f32"] = (m, m.T)
        return self._typed["f32"]

    def forward(self, x):
        """``A x``: the image ``x`` (shape ``shape``) at the samples (float32 in, float32 out)."""
        x = np.asarray(x)
        return self._pair(x.dtype)[0] @ x.reshape(-1)

    def adjoint(self, v):
        """``A^T v``: sample values spread onto the pixels with the same weights."""
        v = np.asarray(v)
        return (self._pair(v.dtype)[1] @ v).reshape(self.shape)

    def column_sums(self):
        """``A^T 1`` as an image: the total weight each pixel carries (0 where unsampled).

        Because the weights are non-negative, ``diag(A^T 1) - A^T A`` is positive
        semidefinite (diagonal dominance): the diagonal majoriser the solvers use.
        """
        return self.adjoint(np.ones(self.n))

    def norm2(self, n_iter=30, seed=0):
        """``||A||²`` (largest eigenvalue of ``A^T A``) by power iteration; 1 on the grid.

        Cached per ``(n_iter, seed)``: every solver on the same operator reuses it.
        """
        if self.on_grid:
            return 1.0
        key = ("norm2", int(n_iter), seed)
        if key in self._typed:
            return self._typed[key]
        rng = np.random.default_rng(seed)
        x = rng.standard_normal(self.shape[0] * self.shape[1])
        lam = 1.0
        t = self._t
        for _ in range(int(n_iter)):           # float64: a safe bound
            y = t @ (self.matrix @ x)
            lam = float(np.linalg.norm(y))
            if lam == 0:
                break
            x = y / lam
        self._typed[key] = lam * 1.01          # a little above: a safe step size bound
        return self._typed[key]

    def image(self, fill=0.0):
        """The samples on their pixels, ``fill`` elsewhere (on-grid operators only)."""
        idx = self.index
        if idx is None:
            raise InputError("image() needs samples at pixel centres (an on-grid operator)")
        z = np.full(self.shape[0] * self.shape[1], fill, dtype=np.float64)
        z[idx] = self.values
        return z.reshape(self.shape)

    def subset(self, keep):
        """The operator restricted to the samples where ``keep`` (bool, shape (n,)) is True."""
        keep = np.asarray(keep, bool)
        return _make(self.values[keep], self.rows[keep], self.cols[keep], self.counts[keep],
                     self.shape, self.operator, self.matrix[keep])


def sample_operator(values, rows, cols, shape, operator="bilinear"):
    """Build the forward operator of measurements at (possibly fractional) positions.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights, metres. Must be finite.
    rows, cols : array_like, shape (n,)
        Positions in pixel units (pixel centres at integers, row 0 the top line),
        ``-0.5 <= rows < H - 0.5`` and ``-0.5 <= cols < W - 0.5``.
    shape : tuple of int
        ``(H, W)`` of the image, at least 2 x 2.
    operator : {"bilinear", "nearest"}
        ``"bilinear"``: each sample is the bilinear interpolation of its four neighbouring
        pixels. ``"nearest"``: positions are rounded to the nearest pixel (halves round
        up). Samples at the same position (``"nearest"``: the same pixel) are merged into
        one with their mean height.

    Returns
    -------
    SampleOperator

    Raises
    ------
    ValueError
        For mismatched lengths, no samples, non-finite heights or positions, positions
        outside the grid, or an unknown operator.
    """
    if operator not in OPERATORS:
        raise InputError(f"operator must be one of {', '.join(OPERATORS)}, got {operator!r}")
    v, r, c, (h, w) = check_samples(values, rows, cols, shape)
    if operator == "nearest":
        ri = np.floor(r + 0.5).astype(np.int64)
        ci = np.floor(c + 0.5).astype(np.int64)
        keep, v, counts = _merge(v, np.column_stack([ri, ci]))
        r, c = ri[keep].astype(np.float64), ci[keep].astype(np.float64)
    else:
        key = np.column_stack([np.round(r / DUPLICATE_TOL_PX), np.round(c / DUPLICATE_TOL_PX)])
        keep, v, counts = _merge(v, key.astype(np.int64))
        r, c = r[keep], c[keep]
        # positions within the duplicate tolerance of a pixel centre are on it
        rr, cr = np.round(r), np.round(c)
        r = np.where(np.abs(r - rr) <= DUPLICATE_TOL_PX, rr, r)
        c = np.where(np.abs(c - cr) <= DUPLICATE_TOL_PX, cr, c)
    n = v.size
    r0, r1, fr = _axis_weights(r, h)
    c0, c1, fc = _axis_weights(c, w)
    if operator == "nearest":
        cols_ = (r0 * w + c0)[:, None]
        data = np.ones((n, 1))
    else:
        cols_ = np.column_stack([r0 * w + c0, r0 * w + c1, r1 * w + c0, r1 * w + c1])
        data = np.column_stack([(1 - fr) * (1 - fc), (1 - fr) * fc, fr * (1 - fc), fr * fc])
    k = cols_.shape[1]
    m = sparse.csr_matrix((data.ravel(), cols_.ravel(), np.arange(0, k * n + 1, k)),
                          shape=(n, h * w))
    m.sum_duplicates()          # clamped borders can name a pixel twice
    m.eliminate_zeros()
    return _make(v, r, c, counts.astype(np.int64), (h, w), operator, m)


def _make(v, r, c, counts, shape, operator, m):
    m = sparse.csr_matrix(m)
    m.sort_indices()
    index = None
    if np.all(np.diff(m.indptr) == 1) and np.all(m.data == 1.0):
        idx = m.indices.astype(np.int64)
        if np.unique(idx).size == idx.size:
            index = idx
    return SampleOperator(v, r, c, counts, tuple(shape), operator, m, m.T, index)
