"""The instrument's height-error sources: their statistics, their continuity across calls, and that a
source left at zero draws nothing (the ideal profile reproduces the earlier simulation)."""

import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.sim.z_errors import IDEAL, ZErrors, ZErrorStreams

TS = 40e-6


def test_ou_noise_has_its_rms_and_correlation():
    e = ZErrors(z_noise_m_rms=0.5e-9, z_noise_correlation_s=1e-3)
    x = ZErrorStreams(e, TS, 3).noise(400_000)          # 16 s: 16 000 correlation times
    # sample rms and lag-1 correlation of an AR(1) of 16 000 correlation times: a few % spread
    assert np.std(x) == pytest.approx(0.5e-9, rel=0.05)
    phi = np.exp(-TS / 1e-3)
    r1 = np.corrcoef(x[:-1], x[1:])[0, 1]
    assert abs(r1 - phi) < 0.002
    lag = 25                                            # one correlation time
    assert np.corrcoef(x[:-lag], x[lag:])[0, 1] == pytest.approx(phi ** lag, abs=0.03)


def test_noise_and_drift_continue_across_calls():
    e = ZErrors(z_noise_m_rms=1e-9, z_noise_correlation_s=2e-3, z_drift_m_per_s=1e-10,
                z_drift_random_walk_m_per_sqrt_s=1e-9, xy_drift_random_walk_m_per_sqrt_s=1e-9)
    a, b = ZErrorStreams(e, TS, 5), ZErrorStreams(e, TS, 5)
    whole = a.noise(1000)
    parts = np.concatenate([b.noise(300), b.noise(700)])
    np.testing.assert_allclose(parts, whole, rtol=1e-12, atol=1e-24)
    t = np.arange(1000) * TS
    da = ZErrorStreams(e, TS, 5).drift(t)
    s = ZErrorStreams(e, TS, 5)
    np.testing.assert_allclose(np.concatenate([s.drift(t[:400]), s.drift(t[400:])]), da, rtol=1e-12, atol=1e-24)


def test_drift_rate_and_walk_scale():
    e = ZErrors(z_drift_m_per_s=7e-11, z_drift_random_walk_m_per_sqrt_s=7e-10)
    t = np.linspace(0, 500, 50_001)
    ends = np.array([ZErrorStreams(e, TS, s).drift(t)[-1] for s in range(400)])
    # the end of 400 walks of 500 s: mean the rate's 35 nm, spread sigma sqrt(T) = 15.7 nm (sd of the sd ~4 %)
    assert ends.mean() == pytest.approx(7e-11 * 500, abs=4 * 15.7e-9 / np.sqrt(400))
    assert ends.std() == pytest.approx(7e-10 * np.sqrt(500), rel=0.15)
    with pytest.raises(ValueError, match="must not decrease"):
        s = ZErrorStreams(e, TS, 0)
        s.drift([1.0, 2.0])
        s.drift([1.5])


def test_path_profile_is_tilt_and_transient():
    e = ZErrors(path_slope_mean=0.01, engage_transient_m=-2e-9, engage_transient_length_m=20e-9)
    x = np.array([0.0, 20e-9, 500e-9])
    p = ZErrorStreams(e, TS, 0).path_profile(x, 0.01)
    np.testing.assert_allclose(p, 0.01 * x - 2e-9 * np.exp(-x / 20e-9), rtol=1e-12)


def test_a_zero_source_draws_nothing_and_sources_do_not_share_streams():
    assert not IDEAL.coloured_noise and not IDEAL.per_path and not IDEAL.lateral_drift
    np.testing.assert_array_equal(ZErrorStreams(IDEAL, TS, 1).noise(10), np.zeros(10))
    # switching the drift on leaves the noise's draws as they were
    n1 = ZErrorStreams(ZErrors(z_noise_m_rms=1e-9, z_noise_correlation_s=1e-3), TS, 2).noise(100)
    both = ZErrorStreams(ZErrors(z_noise_m_rms=1e-9, z_noise_correlation_s=1e-3, z_drift_random_walk_m_per_sqrt_s=1e-9),
                         TS, 2)
    both.drift(np.arange(100) * TS)
    np.testing.assert_array_equal(both.noise(100), n1)


def test_only_keeps_one_source():
    e = ZErrors(tip_radius_m=2e-8, z_noise_m_rms=1e-9, z_noise_correlation_s=1e-3, path_slope_sd=0.01)
    assert e.only("tip") == ZErrors(tip_radius_m=2e-8)
    assert e.only("z_noise") == ZErrors(z_noise_m_rms=1e-9, z_noise_correlation_s=1e-3)


@pytest.mark.parametrize("kw", [{"tip_radius_m": -1e-9}, {"z_noise_m_rms": float("nan")},
                                {"engage_transient_m": 1e-9}])
def test_bad_values_are_refused(kw):
    with pytest.raises(InputError):
        ZErrors(**kw)
