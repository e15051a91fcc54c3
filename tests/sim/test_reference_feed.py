"""Preview and lead of references known ahead, on the scans: exact where the reference holds,
less lag and tracking error on ramps, paths and rasters (measured on the truth plant)."""

import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.control.preview import ramp_lag_samples
from afmscan.plan.paths import plan_path
from afmscan.plan.planner import plan_scan
from afmscan.sim.path_scan import simulate_path
from afmscan.sim.raster import simulate_raster
from afmscan.sim.reference_feed import NO_FEED, ReferenceFeed, feed_window
from afmscan.sim.scan import STATES, ScanTiming, simulate_scan

PREVIEW = ReferenceFeed(preview=True, lead=False)
LEAD = ReferenceFeed(preview=False, lead=True)
BOTH = ReferenceFeed(preview=True, lead=True)
SCAN = STATES.index("scan")


def _grating(n, period):
    yy, xx = np.mgrid[0:n, 0:n]
    return 20e-9 * ((np.sin(2 * np.pi * xx / period) > 0) & (np.sin(2 * np.pi * yy / period) > 0))


def test_feed_window_leads_by_interpolation_and_holds_the_ends():
    r = np.column_stack([np.arange(10.0), 10 * np.arange(10.0)])
    np.testing.assert_array_equal(feed_window(r, -2, 3), r[[0, 0, 0, 1, 2]])
    np.testing.assert_array_equal(feed_window(r, 7, 10, lookahead=3), r[[7, 8, 9, 9, 9, 9]])
    w = feed_window(r, -3, 9, lookahead=2, lead=[2.5, 0.0])
    k = np.arange(-3, 11)
    np.testing.assert_allclose(w[:, 0], np.clip(k + 2.5, 0, 9))     # a ramp led by 2.5 samples
    np.testing.assert_array_equal(w[:, 1], r[np.clip(k, 0, 9), 1])    # no lead on y


def test_feed_checks_and_lead_per_axis(setup):
    ctrl, _ = setup
    with pytest.raises(InputError, match="ReferenceFeed.preview must be True or False"):
        ReferenceFeed(preview=1)
    assert not NO_FEED.active and BOTH.active
    assert ReferenceFeed() == NO_FEED                       # off by default (docs/patterns.md)
    np.testing.assert_array_equal(NO_FEED.lead_samples(ctrl), [0.0, 0.0])
    for feed in (LEAD, BOTH):
        np.testing.assert_allclose(feed.lead_samples(ctrl), [ramp_lag_samples(a, feed.preview) for a in ctrl.axes])
    s = BOTH.summary(ctrl)
    assert s["preview_samples"] == ctrl.config.horizon and set(s["lead_samples"]) == {"x", "y"}


@pytest.mark.parametrize("kind", ["mpc", "linear"])
def test_point_targets_are_scanned_exactly_as_without_the_feed(setup, kind):
    """Random points are constant setpoints (moves, dwells): the feed changes nothing, bit for bit."""
    ctrl, truth = setup
    z = _grating(32, 8)
    plan = plan_scan((32, 32), 1.25e-6, "random", 0.05, seed=1)
    a = simulate_scan(plan, z, ctrl, truth, kind=kind, seed=2, feed=BOTH)
    b = simulate_scan(plan, z, ctrl, truth, kind=kind, seed=2, feed=NO_FEED)
    assert a.times_s == b.times_s
    for k in b.samples:
        np.testing.assert_array_equal(a.samples[k], b.samples[k])
    for k in ("position_m", "u_V", "du_V"):
        np.testing.assert_array_equal(a.trajectory[k], b.trajectory[k])


def _ramp_lag(res, Ts, speed):
    """Mean x error over the middle half of every ramp, in samples of travel at ``speed``."""
    tr = res.trajectory
    on = tr["state"] == SCAN
    edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
    lags = []
    for a, b in zip(edges[::2], edges[1::2]):
        m = slice(a + (b - a) // 4, b - (b - a) // 4)
        e = tr["setpoint_m"][m, 0] - tr["position_m"][m, 0]
        lags.append(e.mean() / (speed * Ts))
    return np.array(lags)


@pytest.fixture(scope="module")
def line_scans(setup):
    """Whole rows (the `lines` pattern: ramps along x) at 10 Hz over 5 um (100 um/s), per feed."""
    ctrl, truth = setup
    z = _grating(32, 8)
    plan = plan_scan((32, 32), 5e-6, "lines", 0.1, seed=0)
    tm = ScanTiming(line_rate_Hz=10.0)
    return {name: simulate_scan(plan, z, ctrl, truth, tm, seed=3, decimate=1, feed=f)
            for name, f in (("none", NO_FEED), ("preview", PREVIEW), ("lead", LEAD), ("both", BOTH))}, tm


def test_ramps_lag_as_the_nominal_loop_and_the_feed_removes_it(setup, line_scans):
    ctrl, _ = setup
    res, tm = line_scans
    speed = tm.scan_speed_m_per_s(5e-6)
    Ts = ctrl.model.Ts_s
    lag = {k: _ramp_lag(r, Ts, speed) for k, r in res.items()}
    nominal = ramp_lag_samples(ctrl.axes[0], False)                  # 52.4 samples on x
    # on the truth plant the ramp lags within 10 % of the design model's lag
    assert np.all(np.abs(lag["none"] - nominal) < 0.1 * nominal)
    # the preview over N samples (N < delay) is a lead of exactly N: the lag drops by N (within 1)
    np.testing.assert_allclose(lag["none"] - lag["preview"], ctrl.config.horizon, atol=1.0)
    # the lead removes it: under 2 samples (0.2 nm at this speed ~ the sensor noise's mean)
    assert np.all(np.abs(lag["lead"]) < 2.0) and np.all(np.abs(lag["both"]) < 2.0)
    rms = {k: r.stats["tracking_error_rms_m"] for k, r in res.items()}
    assert rms["preview"] < 0.95 * rms["none"]
    assert rms["both"] < 0.1 * rms["none"]                           # 206 nm -> 4 nm at 256 px
    # the same time on the ramps (the moves between them may settle a few samples apart: they
    # start from another state), and the tracking error is measured against the ramp itself
    for k in ("engage", "prescan", "scan", "tipup"):
        assert res["both"].times_s[k] == res["none"].times_s[k]
    assert res["both"].times_s["total"] == pytest.approx(res["none"].times_s["total"], rel=0.02)
    tr = res["both"].trajectory
    edges = np.flatnonzero(np.diff(np.r_[0, (tr["state"] == SCAN).astype(int), 0]))
    for a, b in zip(edges[::2], edges[1::2]):           # each ramp starts at the row's first pixel
        np.testing.assert_allclose(tr["setpoint_m"][a:b, 0], np.linspace(0, 31 * 5e-6 / 32, b - a), atol=1e-15)


@pytest.mark.parametrize("pattern", ["spiral", "zigzag"])
def test_paths_are_tracked_with_less_error(setup, pattern):
    """10 Hz over 5 um on 32 px: preview alone cuts the lag by N of ~55 samples; with the lead
    the error drops by over an order of magnitude (238 -> 3.6 nm on the 256 px spiral)."""
    ctrl, truth = setup
    z = _grating(32, 8)
    tm = ScanTiming(line_rate_Hz=10.0)
    plan = plan_path((32, 32), 5e-6, pattern, 0.15, speed_m_per_s=tm.scan_speed_m_per_s(5e-6))
    rms = {}
    for name, f in (("none", NO_FEED), ("preview", PREVIEW), ("both", BOTH)):
        res = simulate_path(plan, z, ctrl, truth, tm, seed=1, feed=f)
        rms[name] = res.stats["tracking_error_rms_m"]
        assert res.stats["feed"]["preview"] == f.preview
    assert 0.88 * rms["none"] < rms["preview"] < 0.97 * rms["none"]
    assert rms["both"] < 0.1 * rms["none"]


def test_raster_tracking_error_drops(setup):
    ctrl, truth = setup
    z = _grating(64, 8)                 # 64 lines: the first trace's step from the rest position weighs 1/64
    a = simulate_raster(z, (5e-6, 5e-6), ctrl, truth, line_rate_Hz=10.0, seed=1, feed=NO_FEED)
    b = simulate_raster(z, (5e-6, 5e-6), ctrl, truth, line_rate_Hz=10.0, seed=1, feed=BOTH)
    assert a.time_s == b.time_s
    assert b.tracking_error_rms_m < 0.4 * a.tracking_error_rms_m    # 210 -> 55 nm here, 43 nm at 256 lines
    assert b.feed["lead"] and a.feed == NO_FEED.summary(ctrl)


def test_cli_feed_options_default_to_the_library():
    from afmscan.cli.options import feed_config

    assert feed_config(None, None) == ReferenceFeed()
    assert feed_config(True, None) == PREVIEW
    assert feed_config(None, True) == LEAD
    assert feed_config(True, True) == BOTH
