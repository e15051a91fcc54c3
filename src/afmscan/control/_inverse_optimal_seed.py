"""The inverse-optimal weights of the built-in NPXY100A, solved ahead of time and shipped.

``Q_i`` of each axis (:func:`afmscan.control.inverse_optimal.design_axis`: two SDPs, ~1 s and
the cvxpy import on a first run) depends only on the axis model and on the code that poses the
SDPs, so the built-in stage's are solved once and shipped in ``inverse_optimal_seed.npz``, keyed
by :func:`seed_key` (the model's arrays and the source of ``inverse_optimal.py``). A model or a
code change gives another key and the SDPs are solved as before; a test checks that the shipped
weights are current and equal a fresh solution. Regenerate with
``python -m afmscan.control._inverse_optimal_seed``.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["seed_key", "load_seed", "SEED_PATH"]

SEED_PATH = os.path.join(os.path.dirname(__file__), "inverse_optimal_seed.npz")
_SEED = None


def seed_key(axis):
    """The key of an axis' weights: its model and the source of the SDPs (no solver versions)."""
    from .._shared.cache import cache_key, source_digest

    return cache_key("inverse-optimal-Q-seed", axis.name, axis.A, axis.B, axis.C, axis.delay_samples, axis.Ts_s,
                     source_digest(os.path.join(os.path.dirname(__file__), "inverse_optimal.py")))[:32]


def load_seed():
    """``{key: Q}`` of the shipped weights (empty if the file is missing or unreadable)."""
    global _SEED
    if _SEED is None:
        try:
            with np.load(SEED_PATH, allow_pickle=False) as z:
                _SEED = {k: np.array(z[k]) for k in z.files}
        except (OSError, ValueError):
            _SEED = {}
    return _SEED


def _write_seed():
    from ..stage import npxy100a
    from .inverse_optimal import design_axis, require_feasible

    out = {}
    for axis in npxy100a().axes:
        res = design_axis(axis)
        require_feasible({axis.name: res})
        out[seed_key(axis)] = np.array(res.Q)
    with open(SEED_PATH, "wb") as fh:
        np.savez_compressed(fh, **out)
    return out


if __name__ == "__main__":
    for k, q in _write_seed().items():
        print(k, q.shape)
