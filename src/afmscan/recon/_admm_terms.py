"""The data step the ADMM's numba path (:mod:`afmscan.recon._admm`) and its numpy twin
(:mod:`afmscan.recon._admm_numpy`) share, below both."""

from __future__ import annotations

import numpy as np

__all__ = ["MIN_ITER"]

#: Iterations before the stopping test applies (the zero-filled start is a fixed point of
#: the first x-update, so early changes say nothing about convergence).
MIN_ITER = 20


def _data_terms(y, idx, shape, dtype):
    """(op or None, dsum, t0 image, start image) of the data step for on/off-grid samples."""
    op = None if isinstance(idx, np.ndarray) else idx
    if op is not None and op.index is not None:
        idx, op = op.index, None
    if op is None:
        dsum = np.zeros(shape, dtype)
        dsum.reshape(-1)[idx] = 1
        t0 = np.zeros(shape, dtype)
        t0.reshape(-1)[idx] = y
        return None, dsum, t0, t0.copy()
    dsum = op.column_sums().astype(dtype)
    aty = op.adjoint(np.asarray(y, np.float64)).astype(dtype)
    start = np.where(dsum > 0, aty / np.maximum(dsum, 1e-12), 0).astype(dtype)
    return op, dsum, aty, start


def _t_image(op, dsum, u, y, dtype):
    """dsum ∘ u - A^T (A u - y): the linearised data step's right-hand side."""
    return (dsum * u - op.adjoint(op.forward(u) - y)).astype(dtype)
