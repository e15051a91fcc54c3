"""The continuous-path scan: times, heights where the stage is, samples off the grid, speed limits."""

import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.plan.paths import CONTINUOUS_PATTERNS, PathPlan, plan_path
from afmscan.sim.path_scan import (check_nominal_speed, check_path_speed, reference_window, simulate_path,
                                   stage_speed_limits)
from afmscan.sim.scan import STATES
from afmscan.sim.z_feedback import z_follow


def _grating(n, period):
    yy, xx = np.mgrid[0:n, 0:n]
    return 20e-9 * ((np.sin(2 * np.pi * xx / period) > 0) & (np.sin(2 * np.pi * yy / period) > 0))


def test_speed_limits_come_from_the_slew_limit(stage_model, setup):
    _, truth = setup
    lim = stage_speed_limits(stage_model, truth)
    g = stage_model.dc_gains()
    for a in stage_model.axis_names:
        assert lim[a] == pytest.approx(0.198 * g[a] * 5e-6 / 40e-6)
    assert 16e-3 < min(lim["x"], lim["y"]) < 18e-3


def test_every_path_fits_the_stage_at_common_speeds(stage_model, setup):
    """At 1 Hz and at 100 Hz (tip speed 2 W f over 5 um) every path is within the velocity limits."""
    _, truth = setup
    lim = stage_speed_limits(stage_model, truth)
    for rate in (1.0, 100.0):
        for pattern in CONTINUOUS_PATTERNS:
            p = plan_path((64, 64), 5e-6, pattern, 0.15, speed_m_per_s=2 * 5e-6 * rate)
            check_path_speed(p, stage_model, truth)
            assert p.peak_axis_speed_m_per_s[0] <= lim["x"] and p.peak_axis_speed_m_per_s[1] <= lim["y"]


def test_too_fast_a_path_is_refused_naming_the_limit(stage_model, setup):
    _, truth = setup
    n = 5
    x = np.linspace(0, 4e-6, n)              # 1 um per 40 us sample: 25 mm/s
    p = PathPlan((16, 16), (5e-6, 5e-6), "zigzag", 0.1, np.column_stack([x, np.zeros(n)]), 40e-6,
                 np.ones((16, 16), bool), 0.5, {})
    with pytest.raises(InputError, match=r"needs 25 mm/s on x but the stage follows at most 17.5 mm/s "
                                         r"\(slew limit 0.198 V/sample.*line-rate at most"):
        check_path_speed(p, stage_model, truth)
    with pytest.raises(InputError, match=r"frame-time at least"):
        check_path_speed(p, stage_model, truth, option="--frame-time")
    with pytest.raises(InputError, match=r"faster than the stage can move \(24.\d mm/s.*line-rate at most 24\d\d Hz"):
        check_nominal_speed(2 * 5e-6 * 3000, 3000, stage_model, truth, "spiral")


def test_reference_window_pads_the_lookahead():
    r = np.arange(20, dtype=float).reshape(10, 2)
    np.testing.assert_array_equal(reference_window(r, 2, 5), r[2:5])
    w = reference_window(r, 7, 10, lookahead=4)
    assert w.shape == (7, 2)
    np.testing.assert_array_equal(w[:3], r[7:10])
    np.testing.assert_array_equal(w[3:], np.repeat(r[-1:], 4, axis=0))


def test_z_follow_continues_across_blocks():
    rng = np.random.default_rng(0)
    h = rng.standard_normal(3000)
    whole = z_follow(h, 40e-6, 1000.0)
    a = z_follow(h[:1000], 40e-6, 1000.0)
    b = z_follow(h[1000:], 40e-6, 1000.0, initial_m=a[-1])
    np.testing.assert_allclose(np.r_[a, b], whole, rtol=1e-12, atol=1e-15)


@pytest.fixture(scope="module")
def spiral_scan(setup):
    ctrl, truth = setup
    z = _grating(48, 12)
    plan = plan_path((48, 48), 1.2e-6, "spiral", 0.3, speed_m_per_s=2 * 1.2e-6 * 2.0, Ts_s=ctrl.model.Ts_s)
    return plan, z, simulate_path(plan, z, ctrl, truth, seed=1, block_samples=4096)


def test_path_scan_times_and_samples(spiral_scan, setup):
    ctrl, _ = setup
    plan, z, res = spiral_scan
    t = res.times_s
    assert t["total"] == pytest.approx(sum(t[k] for k in STATES))
    assert t["total"] == pytest.approx(res.stats["samples"] * ctrl.model.Ts_s)
    assert t["scan"] == pytest.approx(plan.n_samples * ctrl.model.Ts_s)
    s = res.samples
    # one sample per measured pixel, at fractional (off-grid) measured positions
    assert abs(len(s["row"]) / plan.mask.sum() - 1) < 0.15
    assert np.mean(np.abs(s["row"] - np.rint(s["row"])) > 0.05) > 0.5
    assert len(np.unique(np.rint(s["row"]) * 100 + np.rint(s["col"]))) == len(s["row"])
    # heights are the specimen's where the stage really was (away from the grating's edges)
    ri, ci = np.rint(s["true_row"]).astype(int), np.rint(s["true_col"]).astype(int)
    zz = np.pad(z, 1, mode="edge")
    flat = np.array([np.ptp(zz[r:r + 3, c:c + 3]) == 0 for r, c in zip(ri, ci)])
    err = s["height_m"][flat] - z[ri[flat], ci[flat]]
    assert flat.sum() > 50 and np.median(np.abs(err)) < 1e-9
    # the trajectory has the fields the Rerun recording draws
    for k in ("t_s", "setpoint_m", "position_m", "u_V", "du_V", "dhat_V", "active"):
        assert len(res.trajectory[k]) == len(res.trajectory["t_s"]) > 0
    st = res.stats
    assert 0 < st["tracking_error_true_rms_m"] <= st["tracking_error_true_max_m"]
    assert 0 < st["tracking_error_rms_m"] <= st["tracking_error_max_m"]
    assert st["start_settled"] and st["n_lost"] == 0


def test_path_scan_hands_its_pixels_over_in_acquisition_order(spiral_scan):
    """The pixels come in the order the path first reached them (what auto's hold-out reads as a
    trace), not in row-major order."""
    from afmscan.recon.auto import is_trace

    _, _, res = spiral_scan
    s = res.samples
    assert is_trace(s["row"], s["col"])
    # a pixel's mean time runs with the order, except where a later pass crossed it
    assert np.mean(np.diff(s["t_s"]) > 0) > 0.9
    key = np.rint(s["row"]) * 1000 + np.rint(s["col"])
    assert not np.all(np.diff(key) > 0)


def test_path_scan_is_seeded(spiral_scan, setup):
    ctrl, truth = setup
    plan, z, res = spiral_scan
    again = simulate_path(plan, z, ctrl, truth, seed=1, block_samples=4096)
    for k in res.samples:
        np.testing.assert_array_equal(again.samples[k], res.samples[k])
    assert again.stats == res.stats
    other = simulate_path(plan, z, ctrl, truth, seed=2)
    a, b = other.samples["height_m"], res.samples["height_m"]
    assert len(a) != len(b) or not np.allclose(a, b)


def test_faster_paths_track_worse_and_linear_law_runs(setup):
    ctrl, truth = setup
    z = _grating(48, 12)
    errs = []
    for rate in (1.0, 20.0, 200.0):
        p = plan_path((48, 48), 2e-6, "lissajous", 0.2, speed_m_per_s=2 * 2e-6 * rate)
        res = simulate_path(p, z, ctrl, truth, kind="mpc")
        errs.append(res.stats["tracking_error_true_rms_m"])
        s = res.samples            # an overshooting stage measures beside the image: not kept
        assert s["row"].min() >= -0.5 and s["row"].max() < 47.5 and s["col"].min() >= -0.5
    assert errs[2] > 5 * errs[1] > 25 * errs[0]
    # at 1 mm/s the square spiral's outer corners overshoot the 5 um field: those samples are dropped
    sq = plan_path((128, 128), 5e-6, "square-spiral", 0.1, speed_m_per_s=2 * 5e-6 * 100)
    res = simulate_path(sq, np.zeros((128, 128)), ctrl, truth)
    assert res.stats["samples_outside_field"] > 0
    assert res.samples["row"].min() >= -0.5 and res.samples["col"].min() >= -0.5
    lin = simulate_path(p, z, ctrl, truth, kind="linear")
    assert lin.stats["controller"] == "linear" and np.isfinite(lin.stats["tracking_error_true_rms_m"])


def test_path_scan_bad_input(spiral_scan, setup):
    ctrl, truth = setup
    plan, z, _ = spiral_scan
    with pytest.raises(InputError, match="does not match"):
        simulate_path(plan, z[:-1], ctrl, truth)
    bad = plan_path((48, 48), 1.2e-6, "spiral", 0.3, speed_m_per_s=5e-6, Ts_s=20e-6)
    with pytest.raises(InputError, match="sampled every 20 us"):
        simulate_path(bad, z, ctrl, truth)
