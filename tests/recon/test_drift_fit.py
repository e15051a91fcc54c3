"""Fitting z drift and noise from two consecutive rasters (afmscan.recon.drift_fit)."""

import doctest
import math

import numpy as np
import pytest

import afmscan.recon.drift_fit as df
from afmscan._shared.errors import InputError
from afmscan.recon.drift_fit import fit_drift_and_noise, simulate_raster_pair
from afmscan.sim.specimens import cs20ng_specimen

TRUE = dict(drift_rate_m_per_s=0.07e-9, random_walk_m_per_sqrt_s=0.7e-9, noise_rms_m=0.6e-9, noise_lag1=0.5)


def test_doctests():
    assert doctest.testmod(df).failed == 0


@pytest.fixture(scope="module")
def fits():
    z = cs20ng_specimen((256, 256), 2.5e-6, seed=7, rotation_deg=1.5).z_m
    out = []
    for seed in range(3):
        a, b = simulate_raster_pair(z, 1.0, shift_px=(2, -3), seed=seed, **TRUE)
        out.append(fit_drift_and_noise(a, b, 1.0, 9.77e-9, n_model=3, seed=seed))
    return out


def test_fit_recovers_the_parameters(fits):
    T = 256.0 + 2                                   # frame plus the two-row shift, seconds
    rate_sd = 0.7e-9 * math.sqrt(2 / (3 * T))       # the rate's sd from one pair (module docstring)
    for f in fits:
        assert f.shift_px == (2, -3) and f.xy_shift_m == pytest.approx((2 * 9.77e-9, -3 * 9.77e-9))
        assert f.frame_interval_s == 256.0
        # 255 line-to-line changes: the walk's variance to ~9 % (sd), its intensity to ~4.5 %
        assert f.random_walk_m_per_sqrt_s == pytest.approx(0.7e-9, rel=0.15)
        assert abs(f.drift_rate_m_per_s - 0.07e-9) < 3.5 * rate_sd
        assert f.drift_rate_sd_m_per_s == pytest.approx(rate_sd, rel=0.2)
        # 65 k residual pixels: rms and lag-1 are tight
        assert f.noise_rms_m == pytest.approx(0.6e-9, rel=0.03)
        assert f.noise_lag1 == pytest.approx(0.5, abs=0.03)
        # the fitted model reproduces the pair's repeatability: one pair's PSNR scatters by
        # ~0.4 dB between realisations (measured, 6 seeds), so 1 dB against a mean of 3
        assert abs(f.residual_db) < 1.0


def test_white_noise_and_no_drift():
    z = cs20ng_specimen((128, 128), 1.25e-6, seed=1, rotation_deg=1.0).z_m
    a, b = simulate_raster_pair(z, 0.5, drift_rate_m_per_s=0.0, random_walk_m_per_sqrt_s=0.0,
                                noise_rms_m=0.4e-9, noise_lag1=0.0, seed=4)
    f = fit_drift_and_noise(a, b, 0.5, 9.77e-9, crop_px=10, max_shift_px=5, n_model=1)
    assert f.shift_px == (0, 0)
    assert f.noise_rms_m == pytest.approx(0.4e-9, rel=0.05) and abs(f.noise_lag1) < 0.05
    # no walk: what is fitted is the noise's leftover in the line means, well under 0.1 nm/sqrt(s)
    assert f.random_walk_m_per_sqrt_s < 0.1e-9
    assert abs(f.drift_rate_m_per_s) < 0.4e-9 / math.sqrt(128 * 128) / 64 * 10


def test_bad_input():
    with pytest.raises(InputError, match="same shape"):
        fit_drift_and_noise(np.zeros((64, 64)), np.zeros((64, 65)), 1.0, 1e-8)
    with pytest.raises(InputError, match="line_time_s"):
        fit_drift_and_noise(np.zeros((64, 64)), np.zeros((64, 64)), 0.0, 1e-8)
