"""``afmscan calibrate``: z drift and noise fitted from two rasters, written as a profile."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.recon.drift_fit import simulate_raster_pair
from afmscan.sim.instrument import calibrated_profile, load_instrument
from afmscan.sim.specimens import cs20ng_specimen

TRUE = dict(drift_rate_m_per_s=0.07e-9, random_walk_m_per_sqrt_s=0.7e-9, noise_rms_m=0.6e-9, noise_lag1=0.5)
PX = 2.5e-6 / 256


@pytest.fixture(scope="module")
def rasters(tmp_path_factory):
    d = tmp_path_factory.mktemp("cal")
    z = cs20ng_specimen((256, 256), 2.5e-6, seed=7, rotation_deg=1.5).z_m
    a, b = simulate_raster_pair(z, 1.0, shift_px=(2, -3), seed=0, **TRUE)
    np.save(d / "a.npy", a)
    np.save(d / "b.npy", b)
    np.save(d / "small.npy", a[:200])
    return d


def _run(*args):
    return CliRunner().invoke(main, ["calibrate", *map(str, args)])


def test_calibrate_fits_and_writes_a_profile(rasters, tmp_path):
    out = tmp_path / "mine.toml"
    r = _run(rasters / "a.npy", rasters / "b.npy", "--line-rate", "1Hz", "--size", "2.5um", "--out", out, "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    f = d["fit"]
    # the tolerances of tests/recon/test_drift_fit.py (one pair, 256 x 256 px at 1 Hz)
    T = 256.0 + 2
    rate_sd = 0.7e-9 * math.sqrt(2 / (3 * T))
    assert f["shift_px"] == [2, -3] and f["xy_shift_m"] == pytest.approx([2 * PX, -3 * PX])
    assert f["random_walk_m_per_sqrt_s"] == pytest.approx(0.7e-9, rel=0.15)
    assert abs(f["drift_rate_m_per_s"] - 0.07e-9) < 3.5 * rate_sd
    assert f["drift_rate_sd_m_per_s"] == pytest.approx(rate_sd, rel=0.2)
    assert f["noise_rms_m"] == pytest.approx(0.6e-9, rel=0.03)
    assert f["noise_lag1"] == pytest.approx(0.5, abs=0.03)
    assert abs(f["residual_db"]) < 1.0
    assert f["residual_db"] == pytest.approx(f["model_psnr_db"] - f["repeatability_psnr_db"])
    assert d["pixel_size_m"] == pytest.approx(PX) and d["base"] == "npxy100a-2019"
    # the written profile: the base with the fitted values (4 digits), each with its source
    prof = load_instrument(str(out))
    base = load_instrument("npxy100a-2019")
    z = prof.z
    assert z.z_drift_m_per_s == pytest.approx(f["drift_rate_m_per_s"], rel=1e-3)
    assert z.z_drift_random_walk_m_per_sqrt_s == pytest.approx(f["random_walk_m_per_sqrt_s"], rel=1e-3)
    assert z.z_noise_m_rms == pytest.approx(f["noise_rms_m"], rel=1e-3)
    dt_px = 1.0 / 2 / 256
    assert math.exp(-dt_px / z.z_noise_correlation_s) == pytest.approx(f["noise_lag1"], rel=1e-3)
    assert prof.timing.height_noise_m_rms == 0.0 and z.coloured_noise
    # everything else is the base's
    assert z.tip_radius_m == base.z.tip_radius_m and z.path_slope_sd == base.z.path_slope_sd
    assert prof.timing == base.timing
    src = prof.summary()["parameters"]
    for k in ("z_drift_m_per_s", "z_drift_random_walk_m_per_sqrt_s", "z_noise_m_rms", "z_noise_correlation_s"):
        assert src[f"z.{k}"]["source"].startswith("afmscan calibrate ") and "a.npy" in src[f"z.{k}"]["source"]
    assert src["z.tip_radius_m"]["source"] == base.sources["z.tip_radius_m"]["source"]


def test_calibrate_text_output(rasters):
    r = _run(rasters / "a.npy", rasters / "b.npy", "--line-rate", "1Hz", "--size", "2.5um", "--base", "ideal")
    assert r.exit_code == 0, r.output
    for word in ("z drift", "random walk", "lag-1 autocorrelation", "shift", "measured", "residual"):
        assert word in r.output, word


def test_white_noise_goes_to_the_timing():
    class Fit:
        drift_rate_m_per_s, random_walk_m_per_sqrt_s, noise_rms_m, noise_lag1 = 1e-11, 2e-10, 4e-10, -0.02

    p = calibrated_profile("ideal", Fit, 0.5, 128, "test")
    assert p.timing.height_noise_m_rms == pytest.approx(4e-10) and p.z.z_noise_m_rms == 0
    assert p.z.z_noise_correlation_s == 0 and not p.z.coloured_noise
    assert p.z.z_drift_m_per_s == pytest.approx(1e-11)


@pytest.mark.parametrize("case,msg", [
    ("shapes", "same grid"),
    ("missing", "no such file"),
    ("exists", "--force"),
    ("input", "input"),
    ("base", "--base"),
    ("rate", "--line-rate"),
])
def test_calibrate_bad_input(rasters, tmp_path, case, msg):
    a, b = rasters / "a.npy", rasters / "b.npy"
    out = tmp_path / "p.toml"
    args = {"shapes": [a, rasters / "small.npy", "--line-rate", "1Hz"],
            "missing": [a, tmp_path / "none.npy", "--line-rate", "1Hz"],
            "exists": [a, b, "--line-rate", "1Hz", "--out", out],
            "input": [a, b, "--line-rate", "1Hz", "--out", a, "--force"],
            "base": [a, b, "--line-rate", "1Hz", "--base", "no-such-profile"],
            "rate": [a, b, "--line-rate", "0Hz"]}[case]
    if case == "exists":
        out.write_text("mine")
    r = _run(*args)
    assert r.exit_code == 2, r.output
    assert msg in r.output and "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1
    if case == "exists":
        assert out.read_text() == "mine"
