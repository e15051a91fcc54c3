import itertools

import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.plan.adaptive import AdaptiveConfig, round_schedule
from afmscan.plan.planner import plan_scan
from afmscan.sim.adaptive_scan import fast_estimate, simulate_adaptive_scan, target_time_s
from afmscan.sim.scan import STATES, ScanTiming, TargetScan, simulate_scan

TIMING = ScanTiming(line_rate_Hz=4.0)


def _bumps(n=64):
    yy, xx = np.mgrid[0:n, 0:n] / n
    return 10e-9 * (np.exp(-((xx - 0.3) ** 2 + (yy - 0.6) ** 2) / 0.01) + np.sin(6 * xx) * 0.3)


def _ticks(step):
    """A fake clock: every call advances ``step`` seconds (the computing 'takes' step per round)."""
    c = itertools.count()
    return lambda: next(c) * step


def test_target_scan_in_batches_is_the_same_simulation(setup):
    """The stage, the disturbances, the clock and the samples carry over from one batch to the next."""
    ctrl, truth = setup
    z = _bumps()
    plan = plan_scan((64, 64), 2e-6, "mupath", 0.08, seed=1, mupath_length_m=250e-9)
    whole = simulate_scan(plan, z, ctrl, truth, TIMING, seed=3, decimate=1)
    sc = TargetScan(plan.shape, plan.size_m, z, ctrl, truth, TIMING, "mpc", 3, decimate=1)
    k = plan.n_targets // 3
    assert list(sc.scan(plan.segments[:k])) == list(range(k))
    assert list(sc.scan(plan.segments[k:])) == list(range(k, plan.n_targets))
    parts = sc.result()
    for key in whole.samples:
        np.testing.assert_array_equal(parts.samples[key], whole.samples[key], err_msg=key)
    for key in whole.trajectory:
        np.testing.assert_array_equal(parts.trajectory[key], whole.trajectory[key], err_msg=key)
    assert parts.times_s == whole.times_s


@pytest.fixture(scope="module")
def adaptive_run(setup):
    ctrl, truth = setup
    z = _bumps()
    cfg = AdaptiveConfig(round_size=0.2)
    return z, simulate_adaptive_scan(z, 2e-6, ctrl, truth, TIMING, seed=5, fraction=0.1, mupath_length_m=250e-9,
                                     config=cfg, decimate=1, clock=_ticks(1e-3))


def test_adaptive_scan_spends_the_fixed_budget_in_rounds(adaptive_run):
    z, (plan, res) = adaptive_run
    fixed = plan_scan(z.shape, 2e-6, "mupath", 0.1, seed=5, mupath_length_m=250e-9)
    assert plan.n_targets == fixed.n_targets and plan.pattern == "adaptive"
    assert plan.rounds["counts"] == round_schedule(plan.n_targets, 0.4, 0.2, True)
    m = np.zeros(z.shape, bool)
    for r, c, n in plan.segments:
        assert not m[r, c:c + n].any()                  # no μ-path measures a pixel twice
        m[r, c:c + n] = True
    np.testing.assert_array_equal(m, plan.mask)
    assert plan.fraction == pytest.approx(fixed.fraction)
    s = res.samples
    rk = plan.rounds["round_of_target"]
    np.testing.assert_array_equal(s["round"], rk[s["target"]])
    # rounds follow each other in time, on one stage
    recs = plan.rounds["records"]
    for a, b in zip(recs, recs[1:]):
        assert a["t_end_s"] == b["t_start_s"] and a["targets"][1] == b["targets"][0]
    for rd in recs:
        t = s["t_s"][s["round"] == rd["round"]]
        assert rd["t_start_s"] <= t.min() and t.max() <= rd["t_end_s"]
    tr = res.trajectory
    assert len(tr["round"]) == len(tr["t_s"]) and np.all(np.diff(tr["round"]) >= 0)
    assert set(np.unique(tr["round"])) == set(range(len(recs)))


def test_pipelined_choice_uses_the_data_before_the_previous_round(adaptive_run):
    _, (plan, res) = adaptive_run
    recs = plan.rounds["records"]
    n_after = [int(np.sum(res.samples["round"] <= k)) for k in range(len(recs))]
    assert recs[0]["a_priori"] and recs[1]["a_priori"] and not recs[2]["a_priori"]
    for k, rd in enumerate(recs[2:], start=2):
        assert rd["data_rounds"] == k - 1 and rd["n_samples_used"] == n_after[k - 2]
        assert plan.rounds["estimates"][k] is not None and plan.rounds["estimates"][k].shape == (64, 64)


def test_time_is_the_scan_plus_what_the_computing_did_not_overlap(adaptive_run, setup):
    _, (plan, res) = adaptive_run
    t = res.times_s
    assert t["total"] == pytest.approx(sum(t[k] for k in STATES) + t["compute"])
    assert t["compute"] == 0.0                          # 1 ms of computing hides behind every round
    assert sum(np.asarray(res.trajectory["state"]) == STATES.index("scan")) * 40e-6 == pytest.approx(t["scan"])
    ad = res.stats["adaptive"]
    assert ad["wait_s"] == 0.0 and ad["overlap_margin_min_s"] > 0
    # a slow computer: every choice takes 100 s, far longer than a round; the excess is charged
    ctrl, truth = setup
    z = _bumps()
    kw = dict(fraction=0.1, mupath_length_m=250e-9, seed=5, decimate=1)
    plan2, slow = simulate_adaptive_scan(z, 2e-6, ctrl, truth, TIMING, config=AdaptiveConfig(round_size=0.2),
                                         clock=_ticks(100.0), **kw)
    recs = plan2.rounds["records"]
    expect = sum(100.0 - (recs[k - 1]["t_end_s"] - recs[k - 1]["t_start_s"]) for k in range(2, len(recs)))
    assert slow.times_s["compute"] == pytest.approx(expect)
    for key in ("row", "col", "height_m"):            # the samples do not depend on the clock
        np.testing.assert_array_equal(slow.samples[key], res.samples[key])
    # not pipelined: the stage waits for every choice, all charged
    plan3, wait = simulate_adaptive_scan(z, 2e-6, ctrl, truth, TIMING, clock=_ticks(0.5),
                                         config=AdaptiveConfig(round_size=0.2, pipelined=False), **kw)
    n_chosen = sum(not r["a_priori"] for r in plan3.rounds["records"])
    assert n_chosen == len(plan3.rounds["counts"]) - 1
    assert wait.times_s["compute"] == pytest.approx(0.5 * n_chosen)
    assert all(r["data_rounds"] == r["round"] for r in plan3.rounds["records"])


def test_adaptive_scan_is_seeded(adaptive_run, setup):
    z, (plan, res) = adaptive_run
    ctrl, truth = setup
    plan2, res2 = simulate_adaptive_scan(z, 2e-6, ctrl, truth, TIMING, seed=5, fraction=0.1, mupath_length_m=250e-9,
                                         config=AdaptiveConfig(round_size=0.2), decimate=1, clock=_ticks(1e-3))
    np.testing.assert_array_equal(plan2.segments, plan.segments)
    for key in res.samples:
        np.testing.assert_array_equal(res2.samples[key], res.samples[key])


def test_fast_estimate_follows_a_smooth_surface():
    n = 96
    yy, xx = np.mgrid[0:n, 0:n] / n
    z = 5e-9 * (np.sin(3 * xx) + np.cos(2 * yy))
    m = np.random.default_rng(0).random((n, n)) < 0.1
    r, c = np.nonzero(m)
    est = fast_estimate(z[m], r, c, (n, n))
    assert est.shape == (n, n)
    assert np.sqrt(np.mean((est - z) ** 2)) < 0.02 * np.ptp(z)
    full = fast_estimate(z[m], r, c, (n, n), downsample=1)
    assert np.sqrt(np.mean((full - z) ** 2)) < 0.02 * np.ptp(z)


def test_fast_estimate_gives_a_gmrf_std_that_is_smaller_at_the_samples():
    n = 96
    yy, xx = np.mgrid[0:n, 0:n] / n
    z = 5e-9 * (np.sin(3 * xx) + np.cos(2 * yy))
    m = np.zeros((n, n), bool)
    m[::8, :] = True                                   # lines 8 px apart
    r, c = np.nonzero(m)
    est, sd, hyper = fast_estimate(z[m], r, c, (n, n), "gmrf", return_std=True, n_samples=8)
    assert est.shape == sd.shape == (n, n) and np.all(sd >= 0)
    assert np.sqrt(np.mean((est - z) ** 2)) < 0.05 * np.ptp(z)
    assert sd[m].mean() < 0.7 * sd[4::8, :].mean()     # between the lines the posterior is less sure
    est2, sd2, hyper2 = fast_estimate(z[m], r, c, (n, n), "gmrf", return_std=True, n_samples=8, hyper=hyper)
    assert hyper2 == hyper                             # given hyper-parameters are used, not refitted
    np.testing.assert_allclose(est2, est, rtol=1e-6, atol=1e-6 * np.ptp(z))
    with pytest.raises(InputError, match="gmrf"):
        fast_estimate(z[m], r, c, (n, n), "tps", return_std=True)


def test_std_slope_chooses_from_the_gmrf_std_and_differs_from_erd(adaptive_run, setup):
    z, (plan, res) = adaptive_run
    assert res.stats["adaptive"]["rule"] == "erd" and res.stats["adaptive"]["estimate_hyper"] is None
    ctrl, truth = setup
    plan_s, res_s = simulate_adaptive_scan(z, 2e-6, ctrl, truth, TIMING, seed=5, fraction=0.1, mupath_length_m=250e-9,
                                           config=AdaptiveConfig(round_size=0.2, rule="std_slope"), decimate=1,
                                           clock=_ticks(1e-3))
    ad = res_s.stats["adaptive"]
    assert ad["rule"] == "std_slope" and ad["estimate"].startswith("gmrf")
    assert ad["estimate_hyper"]["range_px"] > 0
    assert plan_s.n_targets == plan.n_targets and ad["n_unplaced"] == 0
    k = sum(plan.rounds["counts"][:2])                 # the a-priori rounds are the same, the rest is not
    np.testing.assert_array_equal(plan_s.segments[:k], plan.segments[:k])
    assert not np.array_equal(plan_s.segments[k:], plan.segments[k:])
    plan_t, res_t = simulate_adaptive_scan(z, 2e-6, ctrl, truth, TIMING, seed=5, fraction=0.1, mupath_length_m=250e-9,
                                           config=AdaptiveConfig(round_size=0.2, rule="std_slope", slope_method="tps"),
                                           decimate=1, clock=_ticks(1e-3))
    ad_t = res_t.stats["adaptive"]                     # the std from the GMRF, the slope from the thin plate
    assert ad_t["estimate"].startswith("gmrf") and ad_t["estimate"].endswith("slope from tps")
    assert ad_t["estimate_hyper"] == ad["estimate_hyper"] and plan_t.n_targets == plan.n_targets


def test_target_time_matches_the_simulated_states(setup):
    ctrl, _ = setup
    t = target_time_s(TIMING, 13, 2e-6 / 64, 2e-6, ctrl.model.Ts_s)
    plan = plan_scan((64, 64), 2e-6, "mupath", 0.02, seed=0, mupath_length_m=13 * 2e-6 / 64)
    res = simulate_scan(plan, _bumps(), ctrl, setup[1], TIMING, seed=0)
    per = (res.times_s["total"] - res.times_s["move"]) / plan.n_targets
    assert t == pytest.approx(per, rel=1e-9)


def test_bad_input_is_refused(setup):
    ctrl, truth = setup
    with pytest.raises(InputError, match="out of reach"):
        simulate_adaptive_scan(_bumps(), 2e-6, ctrl, truth, TIMING, fraction=0.9, mupath_length_m=1.3e-6)
    with pytest.raises(InputError, match="NaN"):
        z = _bumps()
        z[3, 3] = np.nan
        simulate_adaptive_scan(z, 2e-6, ctrl, truth, TIMING)
    with pytest.raises(InputError, match="AdaptiveConfig"):
        simulate_adaptive_scan(_bumps(), 2e-6, ctrl, truth, TIMING, config={"round_size": 0.2})


def test_adaptive_rounds_get_the_reference_feed(adaptive_run, setup):
    """The feed reaches every round's ramps: off (the default) it is the scan without it, bit for bit;
    with preview and lead the ramps' lag drops from the nominal loop's ~52 samples to under 2."""
    from afmscan.control.preview import ramp_lag_samples
    from afmscan.sim.reference_feed import NO_FEED, PREVIEW_AND_LEAD

    z, (plan, res) = adaptive_run
    ctrl, truth = setup
    kw = dict(seed=5, fraction=0.1, mupath_length_m=250e-9, config=AdaptiveConfig(round_size=0.2), decimate=1)
    plan_off, off = simulate_adaptive_scan(z, 2e-6, ctrl, truth, TIMING, clock=_ticks(1e-3), feed=NO_FEED, **kw)
    np.testing.assert_array_equal(plan_off.segments, plan.segments)
    for key in res.samples:
        np.testing.assert_array_equal(off.samples[key], res.samples[key], err_msg=key)
    for key in res.trajectory:
        np.testing.assert_array_equal(off.trajectory[key], res.trajectory[key], err_msg=key)
    assert off.times_s == res.times_s and res.stats["feed"] == NO_FEED.summary(ctrl)
    plan_on, on = simulate_adaptive_scan(z, 2e-6, ctrl, truth, TIMING, clock=_ticks(1e-3), feed=PREVIEW_AND_LEAD,
                                         **kw)
    assert on.stats["feed"]["preview"] and on.stats["feed"]["lead"]
    assert plan_on.n_targets == plan.n_targets and len(plan_on.rounds["records"]) == len(plan.rounds["records"])

    def lags(r):                                       # mean x error over each ramp's middle half, in samples
        tr, speed = r.trajectory, TIMING.scan_speed_m_per_s(2e-6)
        edges = np.flatnonzero(np.diff(np.r_[0, (tr["state"] == STATES.index("scan")).astype(int), 0]))
        out = []
        for a, b in zip(edges[::2], edges[1::2]):
            m = slice(a + (b - a) // 4, b - (b - a) // 4)
            out.append(np.mean(tr["setpoint_m"][m, 0] - tr["position_m"][m, 0]) / (speed * ctrl.model.Ts_s))
        return np.array(out)

    nominal = ramp_lag_samples(ctrl.axes[0], False)
    lag_off, lag_on = lags(res), lags(on)
    assert len(lag_off) == len(lag_on) == plan.n_targets
    # measured: 53.1 +- 0.53 samples off, 0.61 +- 0.54 with the feed (the +-: sensor noise on a 250 nm ramp)
    assert np.all(np.abs(lag_off - nominal) < 0.1 * nominal)
    assert abs(lag_on.mean()) < 1.0 and np.all(np.abs(lag_on) < 3.0)
    assert on.stats["tracking_error_rms_m"] < 0.1 * res.stats["tracking_error_rms_m"]     # 31.8 -> 1.9 nm


def test_activity_test_runs_before_every_choice_from_data(adaptive_run):
    z, (plan, res) = adaptive_run
    recs = [r for r in plan.rounds["records"] if not r["a_priori"]]
    assert recs and all(r["activity_test"] is not None and np.isfinite(r["activity_test"]["r"]) for r in recs)
    ad = res.stats["adaptive"]
    assert len(ad["activity_test"]) == len(recs)
    assert ad["n_rounds_spread_fallback"] == sum(not r["activity_test"]["predictive"] for r in recs)


def test_a_featureless_noisy_specimen_is_allocated_as_before_any_data(setup):
    """Nothing to find (a flat specimen, height noise only): every round chosen from data falls back
    to the spread-out allocation, for each rule; without the test the noise's activity moves the paths."""
    ctrl, truth = setup
    z = np.zeros((64, 64))
    tm = ScanTiming(line_rate_Hz=4.0, height_noise_m_rms=1e-9)
    runs = {}
    for rule in ("erd", "std_slope"):
        for test in (True, False):
            cfg = AdaptiveConfig(round_size=0.2, rule=rule, activity_test=test)
            runs[rule, test] = simulate_adaptive_scan(z, 2e-6, ctrl, truth, tm, seed=2, fraction=0.1,
                                                      mupath_length_m=250e-9, config=cfg, decimate=1,
                                                      clock=_ticks(1e-3))
    for rule in ("erd", "std_slope"):
        plan, res = runs[rule, True]
        ad = res.stats["adaptive"]
        assert ad["n_rounds_spread_fallback"] == len(ad["activity_test"]) > 0
    # with the fallback both rules allocate alike; without it they follow the noise, differently
    np.testing.assert_array_equal(runs["erd", True][0].segments, runs["std_slope", True][0].segments)
    assert not np.array_equal(runs["erd", True][0].segments, runs["erd", False][0].segments)
