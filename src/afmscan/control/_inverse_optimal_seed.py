"""The inverse-optimal weights of the built-in NPXY100A, solved ahead of time and shipped.

``Q_i`` of each axis (:func:`afmscan.control.inverse_optimal.design_axis`: two SDPs, ~1 s and
the cvxpy import on a first run) depends only on the axis model and on the code that poses the
SDPs, so the built-in stage's are solved once and shipped in ``inverse_optimal_seed.npz`` with
the gain ``K_i`` they make optimal.

A shipped weight is used because it is *valid for the model in hand*, never because a hash of
the model's computed arrays matches (those differ in their last bits from one CPU or BLAS code
path to another): the entry of the axis' name, order, delay and sample period is taken when it
was made by the same SDP code (the digest of ``inverse_optimal.py``, source text: the same
everywhere) and passes :func:`afmscan.control.inverse_optimal.check_weights` (the stored gain
places this model's target poles, and ``Q`` makes it LQR-optimal). Any other model, or a code
change, falls through to the SDPs as before; a test checks that the shipped weights are current
and equal a fresh solution. Regenerate with ``python -m afmscan.control._inverse_optimal_seed``.
"""

from __future__ import annotations

import json
import os

import numpy as np
from .._shared.fileio import atomic_open
from ..stage import npxy100a
from .inverse_optimal import check_weights, design_axis, require_feasible, sdp_code_digest

__all__ = ["seeded_weights", "load_seed", "sdp_source_digest", "SEED_PATH", "SEED_FORMAT"]

SEED_PATH = os.path.join(os.path.dirname(__file__), "inverse_optimal_seed.npz")
SEED_FORMAT = 2
_SEED = None


def sdp_source_digest():
    """Digest of the source of the code that poses the SDPs (:func:`~afmscan.control.inverse_optimal.sdp_code_digest`)."""
    return sdp_code_digest()


def _axis_id(axis):
    return {"name": axis.name, "order": int(axis.order), "delay_samples": int(axis.delay_samples),
            "Ts_s": repr(float(axis.Ts_s))}


def load_seed():
    """``{"meta": dict, "arrays": {name: array}}`` of the shipped weights (empty if missing or unreadable)."""
    global _SEED
    if _SEED is None:
        try:
            with np.load(SEED_PATH, allow_pickle=False) as z:
                arrays = {k: np.array(z[k]) for k in z.files}
            meta = json.loads(str(arrays.pop("meta")))
            if meta.get("format") != SEED_FORMAT:
                raise ValueError("another seed format")
            _SEED = {"meta": meta, "arrays": arrays}
        except (OSError, ValueError, KeyError, TypeError):
            _SEED = {"meta": {}, "arrays": {}}
    return _SEED


def seeded_weights(axis, with_facts=False):
    """The shipped ``(Q, K)`` of ``axis`` if they are valid for this model, else None.

    Parameters
    ----------
    axis : AxisModel
    with_facts : bool
        Also return why (the entry found and :func:`check_weights`' figures).

    Returns
    -------
    (ndarray (n, n), ndarray (1, n)) or None, and a dict if ``with_facts``
    """
    seed = load_seed()
    meta, arrays = seed["meta"], seed["arrays"]
    facts = {"entry": False, "same_code": meta.get("sdp_source") == sdp_source_digest()}
    entry = meta.get("axes", {}).get(axis.name)
    Q = K = None
    if entry is not None and {k: entry.get(k) for k in _axis_id(axis)} == _axis_id(axis):
        Q, K = arrays.get(f"{axis.name}.Q"), arrays.get(f"{axis.name}.K")
        facts["entry"] = Q is not None and K is not None
    out = None
    if facts["entry"] and facts["same_code"]:
        ok, figures = check_weights(axis, Q, K)
        facts.update(figures, valid=ok)
        if ok:
            out = (np.array(Q), np.array(K))
    return (out, facts) if with_facts else out


def _write_seed():
    arrays, axes = {}, {}
    for axis in npxy100a().axes:
        res = design_axis(axis)
        require_feasible({axis.name: res})
        arrays[f"{axis.name}.Q"] = np.array(res.Q)
        arrays[f"{axis.name}.K"] = np.array(res.K)
        axes[axis.name] = {**_axis_id(axis), "fingerprint": axis.fingerprint(), "solver": res.solver,
                           "gain_rel_error": res.gain_rel_error}
    meta = {"format": SEED_FORMAT, "sdp_source": sdp_source_digest(), "axes": axes}
    with atomic_open(SEED_PATH, "wb", overwrite=True) as fh:
        np.savez_compressed(fh, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    global _SEED
    _SEED = None
    return meta


if __name__ == "__main__":
    print(json.dumps(_write_seed(), indent=1))
