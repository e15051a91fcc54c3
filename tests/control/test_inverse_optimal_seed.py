"""The shipped inverse-optimal weights of the built-in stage are current and equal a fresh solution."""

import numpy as np

from afmscan.control import _inverse_optimal_seed as seed
from afmscan.control.inverse_optimal import design_axis


def test_the_shipped_weights_are_current_and_right(stage_model):
    shipped = seed.load_seed()
    for axis in stage_model.axes:
        key = seed.seed_key(axis)
        assert key in shipped, (f"the shipped weights of axis {axis.name} are stale (the model or "
                                "inverse_optimal.py changed): python -m afmscan.control._inverse_optimal_seed")
        fresh = np.array(design_axis(axis).Q)
        q = shipped[key]
        assert q.shape == fresh.shape
        assert np.linalg.norm(q - fresh) <= 1e-6 * np.linalg.norm(fresh)


def test_a_changed_model_is_not_seeded(stage_model):
    import dataclasses

    axis = stage_model.axes[0]
    other = dataclasses.replace(axis, A=axis.A * 0.999)
    assert seed.seed_key(other) not in seed.load_seed()
    assert seed.seed_key(stage_model.axes[0]) != seed.seed_key(stage_model.axes[1])


def test_the_design_uses_the_seed_without_solving(stage_model, monkeypatch, tmp_path):
    from afmscan.control import mpc
    import afmscan.control.inverse_optimal as io_mod

    monkeypatch.setenv("AFMSCAN_CACHE_DIR", str(tmp_path))
    mpc._INVERSE_Q_CACHE.clear()
    monkeypatch.setattr(io_mod, "design_axis", None)          # solving would fail
    q = mpc._inverse_optimal_Q(stage_model.axes[1])
    assert np.array_equal(q, seed.load_seed()[seed.seed_key(stage_model.axes[1])])
    mpc._INVERSE_Q_CACHE.clear()
