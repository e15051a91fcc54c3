"""The shipped inverse-optimal weights of the built-in stage: current, right, and accepted because
they are valid for the model in hand (never because the last bits of its arrays hash to a key)."""

import dataclasses
import sys

import numpy as np
import pytest

from afmscan.control import _inverse_optimal_seed as seed
from afmscan.control.inverse_optimal import GAIN_TOL, POLE_TOL, check_weights, design_axis


def _perturbed(axis, rel, rng):
    """The axis with every array entry changed by a relative ``rel`` (as another CPU's last bits would)."""
    f = lambda M: M * (1 + rel * rng.standard_normal(M.shape))  # noqa: E731
    return dataclasses.replace(axis, A=f(axis.A), B=f(axis.B), C=f(axis.C))


def test_the_shipped_weights_are_current_and_right(stage_model):
    meta = seed.load_seed()["meta"]
    assert meta.get("sdp_source") == seed.sdp_source_digest(), (
        "the shipped weights are stale (inverse_optimal.py changed): python -m afmscan.control._inverse_optimal_seed")
    for axis in stage_model.axes:
        got, facts = seed.seeded_weights(axis, with_facts=True)
        assert got is not None, (f"the shipped weights of axis {axis.name} are not valid for the model "
                                 f"({facts}): python -m afmscan.control._inverse_optimal_seed")
        q, k = got
        fresh = design_axis(axis)
        assert q.shape == fresh.Q.shape
        # a fresh solve on this machine agrees to the SDP solver's accuracy (1e-6 relative, with a
        # factor 10 for the PSD projection of a nearly rank-one Q)
        assert np.linalg.norm(q - fresh.Q) <= 1e-5 * np.linalg.norm(fresh.Q)
        assert np.linalg.norm(k - fresh.K) <= 1e-6 * np.linalg.norm(fresh.K)


def test_a_changed_model_is_not_seeded(stage_model):
    for axis in stage_model.axes:
        for other in (dataclasses.replace(axis, A=axis.A * 0.999),
                      _perturbed(axis, 1e-6, np.random.default_rng(1))):
            got, facts = seed.seeded_weights(other, with_facts=True)
            assert got is None and facts["entry"] and facts["pole_error"] > POLE_TOL
    x, y = stage_model.axes
    assert seed.seeded_weights(dataclasses.replace(y, name="x")) is None       # y's arrays under x's name


@pytest.mark.parametrize("rel", [0.0, 1e-13, 1e-12])
def test_last_bit_changes_keep_the_seed(stage_model, rel):
    """A model whose arrays differ from the one the seed was made on in their last bits (another
    CPU, BLAS or libm) is still seeded: the check's figures stay far inside their tolerances."""
    rng = np.random.default_rng(7)
    for axis in stage_model.axes:
        got, facts = seed.seeded_weights(_perturbed(axis, rel, rng), with_facts=True)
        assert got is not None, facts
        assert facts["pole_error"] <= POLE_TOL / 10 and facts["gain_rel_error"] <= GAIN_TOL / 10


def test_check_weights_refuses_what_is_not_a_design(stage_model):
    axis = stage_model.axes[0]
    q, k = seed.seeded_weights(axis)
    assert check_weights(axis, q, k)[0]
    assert not check_weights(axis, q, k * 1.001)[0]            # another gain
    assert not check_weights(axis, 2 * q, k)[0]                # Q that makes another gain optimal
    assert not check_weights(axis, q[:-1, :-1], k)[0]          # wrong shape
    bad = q.copy()
    bad[0, 1] += 1.0
    assert not check_weights(axis, bad, k)[0]                  # not symmetric
    assert not check_weights(axis, np.full_like(q, np.nan), k)[0]


def test_the_design_uses_the_seed_without_solving(stage_model, monkeypatch, tmp_path):
    from afmscan.control import mpc
    import afmscan.control.inverse_optimal as io_mod

    monkeypatch.setenv("AFMSCAN_CACHE_DIR", str(tmp_path))
    mpc._INVERSE_Q_CACHE.clear()
    monkeypatch.setattr(io_mod, "design_axis", None)          # solving would fail
    for rel in (0.0, 1e-12):
        mpc._INVERSE_Q_CACHE.clear()
        axis = _perturbed(stage_model.axes[1], rel, np.random.default_rng(3))
        q = mpc._inverse_optimal_Q(axis)
        assert np.array_equal(q, seed.seeded_weights(stage_model.axes[1])[0])
    mpc._INVERSE_Q_CACHE.clear()


def test_a_cold_design_imports_neither_cvxpy_nor_scipy_signal(tmp_path):
    import subprocess

    code = ("import sys; from afmscan.stage import npxy100a; from afmscan.control import design_controller;"
            "design_controller(npxy100a()); print('cvxpy' in sys.modules, 'scipy.signal' in sys.modules)")
    env = {"AFMSCAN_CACHE_DIR": str(tmp_path), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False"]
