"""The z loop's lag: numba kernel, numpy twin and scipy's ``lfilter`` agree bit for bit."""

import numpy as np
import pytest
from scipy.signal import lfilter

from afmscan.sim import _zloop_kernel, _zloop_numpy
from afmscan.sim.z_feedback import z_follow


def _lfilter_reference(h, a, prev):
    # The formula the simulator used before the kernel: lfilter with its state set so that
    # y(-1) = prev.
    zi = np.array([(1.0 - a) * prev])
    y, _ = lfilter([a], [1.0, -(1.0 - a)], h, zi=zi)
    return y


@pytest.mark.parametrize("a", [1e-4, 0.05, 0.5, 0.999])
def test_kernel_twin_and_lfilter_agree_bit_for_bit(a):
    rng = np.random.default_rng(3)
    h = np.cumsum(rng.normal(scale=1e-9, size=5000))
    prev = -2.5e-9
    k = _zloop_kernel.first_order_lag(h, a, prev)
    n = _zloop_numpy.first_order_lag(h, a, prev)
    ref = _lfilter_reference(h, a, prev)
    assert np.array_equal(k, n)
    assert np.array_equal(k, ref)


def test_z_follow_backends_agree_and_continue_across_blocks():
    rng = np.random.default_rng(4)
    h = rng.normal(scale=10e-9, size=(3, 400))
    a = z_follow(h, 40e-6, 2000.0, backend="numba")
    b = z_follow(h, 40e-6, 2000.0, backend="numpy")
    assert np.array_equal(a, b)
    # Cut into two blocks, continued with initial_m: the same trace.
    flat = h.reshape(-1)
    first = z_follow(flat[:500], 40e-6, 2000.0)
    second = z_follow(flat[500:], 40e-6, 2000.0, initial_m=first[-1])
    assert np.array_equal(np.concatenate([first, second]), a.reshape(-1))
    # The lag is real: a step is followed, not copied.
    step = np.r_[np.zeros(10), np.ones(200)]
    y = z_follow(step, 40e-6, 2000.0)
    assert 0 < y[10] < 1 and y[-1] > 0.999


def test_z_follow_rejects_an_unknown_backend():
    with pytest.raises(ValueError, match="backend"):
        z_follow(np.ones(4), 40e-6, 2000.0, backend="fortran")


@pytest.mark.parametrize("max_drop", [1e-12, 1e-10, 1e-9])
def test_descent_limited_kernel_and_twin_agree(max_drop):
    rng = np.random.default_rng(5)
    h = np.cumsum(rng.normal(scale=1e-9, size=5000))
    k = _zloop_kernel.descent_limited_lag(h, 0.1, 0.0, max_drop)
    n = _zloop_numpy.descent_limited_lag(h, 0.1, 0.0, max_drop)
    assert np.array_equal(k, n)          # the same operations in the same order, as for the plain lag


def test_descent_bound_slows_only_the_fall():
    """Parachuting: a step down is followed at the bounded rate, a step up at the loop's speed (to rounding); no
    sample falls faster than the bound; an unbounded loop is the plain lag bit for bit."""
    Ts, bw, vmax = 40e-6, 465.0, 12e-6
    down = np.r_[np.zeros(10), -20e-9 * np.ones(300)]
    y = z_follow(down, Ts, bw, descent_max_m_per_s=vmax)
    assert np.min(np.diff(y)) >= -vmax * Ts * (1 + 1e-12)
    assert y[10 + 20] == pytest.approx(-21 * vmax * Ts, rel=1e-9)      # still falling at the bound
    assert y[-1] == pytest.approx(-20e-9, abs=1e-12)
    up = -down
    # The same recursion in another algebraic form: equal to rounding (300 steps of 1e-16).
    np.testing.assert_allclose(z_follow(up, Ts, bw, descent_max_m_per_s=vmax), z_follow(up, Ts, bw),
                               rtol=1e-13, atol=1e-22)
    np.testing.assert_array_equal(z_follow(down, Ts, bw, descent_max_m_per_s=np.inf), z_follow(down, Ts, bw))
    with pytest.raises(ValueError, match="descent"):
        z_follow(down, Ts, bw, descent_max_m_per_s=0.0)
