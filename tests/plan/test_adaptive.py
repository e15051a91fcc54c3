import numpy as np
import pytest
from scipy import ndimage

from afmscan._shared.errors import InputError
from afmscan.plan.adaptive import (DEFAULT_RULE, AdaptiveConfig, activity_map, activity_test, adaptive_budget,
                                   adaptive_config, information_map, order_round, path_slope, plan_adaptive,
                                   round_schedule, select_mupaths, split_halves, std_profile)
from afmscan.plan.patterns import mupaths
from afmscan.plan.planner import plan_pattern, plan_scan


def _mask(segs, shape):
    m = np.zeros(shape, bool)
    for r, c, n in segs:
        assert not m[r, c:c + n].any()             # no two μ-paths overlap
        m[r, c:c + n] = True
    return m


@pytest.mark.parametrize("pipelined", [True, False])
@pytest.mark.parametrize("n,first,size", [(514, 0.4, 0.15), (10, 0.5, 0.2), (1, 0.4, 0.15), (7, 1.0, 0.3),
                                          (100, 0.05, 0.5)])
def test_round_schedule_spends_the_budget(n, first, size, pipelined):
    counts = round_schedule(n, first, size, pipelined)
    assert sum(counts) == n and min(counts) >= 1
    n1 = max(1, round(first * n))
    k = 2 if (pipelined and n1 >= 2) else 1
    assert sum(counts[:k]) == n1                       # the first share, split in two when pipelined
    later = counts[k:]
    assert all(c == max(1, round(size * n)) for c in later[:-1]) and (not later or later[-1] <= max(1, round(size * n)))


@pytest.mark.parametrize("kw", [{"first_round": 0}, {"first_round": 1.2}, {"round_size": 0}, {"round_size": float("nan")},
                                {"alpha": -1}, {"activity_sigma_px": 0}, {"estimate_method": "bp-tv"},
                                {"estimate_downsample": 0}, {"rule": "slads"}, {"std_power": -1},
                                {"std_area_power": float("inf")}, {"rule": "std_slope", "estimate_method": "tps"},
                                {"estimate_std_samples": 1}, {"activity_test_z": -1.0},
                                {"slope_method": "bp-tv"}])
def test_config_refuses_bad_values(kw):
    with pytest.raises(InputError):
        AdaptiveConfig(**kw)


def test_adaptive_config_of_the_cli_keeps_library_defaults():
    assert adaptive_config() is None
    c = adaptive_config(round_size=0.25)
    assert c.round_size == 0.25 and c.first_round == AdaptiveConfig().first_round and c.pipelined
    assert adaptive_config(pipelined=False).pipelined is False
    with pytest.raises(InputError, match="--first-round"):
        adaptive_config(first_round=2.0)


def test_budget_is_the_fixed_plans():
    for f in (0.05, 0.1, 0.15):
        assert adaptive_budget((512, 512), f, 51) == len(mupaths((512, 512), f, 51, 0)[1])
    with pytest.raises(InputError, match="out of reach"):
        adaptive_budget((64, 64), 0.9, 40)


def test_activity_is_normalised_and_floored():
    flat = activity_map(np.zeros((20, 30)), 2.0, 0.5)
    np.testing.assert_allclose(flat, 1.5)
    x = np.zeros((40, 40))
    x[:, 20:] = 1e-8                                   # a step edge
    a = activity_map(x, 2.0, 0.5)
    assert a.mean() == pytest.approx(1.5) and a.min() >= 0.5 - 1e-12
    assert a[:, 18:22].mean() > 5 * a[:, :10].mean()   # the edge is where the activity is


def test_information_is_zero_on_measured_pixels_and_grows_with_distance():
    m = np.zeros((30, 30), bool)
    m[15, 10:20] = True
    info = information_map(m, np.ones((30, 30)), alpha=2.0)
    assert np.all(info[m] == 0)
    d = ndimage.distance_transform_edt(~m)
    np.testing.assert_allclose(info, d ** 2)


def test_selection_stays_off_measured_pixels_inside_the_grid_and_is_seeded():
    rng = np.random.default_rng(3)
    m0 = rng.random((64, 80)) < 0.05
    act = activity_map(rng.standard_normal((64, 80)), 2.0, 0.5)
    a = select_mupaths(m0, act, 30, 12, seed=1)
    b = select_mupaths(m0, act, 30, 12, seed=1)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (30, 3) and np.all(a[:, 2] == 12)
    assert np.all(a[:, 1] >= 0) and np.all(a[:, 1] + 12 <= 80) and np.all((a[:, 0] >= 0) & (a[:, 0] < 64))
    m = _mask(a, m0.shape)
    assert not (m & m0).any()


def test_selection_stops_when_no_place_is_left():
    segs = select_mupaths(np.zeros((4, 10), bool), np.ones((4, 10)), 50, 5)
    m = _mask(segs, (4, 10))
    assert 4 <= len(segs) <= 8
    for row in ~m:                                     # no free run of 5 pixels is left in any row
        runs = np.diff(np.flatnonzero(np.diff(np.r_[0, row.astype(int), 0])))[::2]
        assert runs.size == 0 or runs.max() < 5


def test_flat_activity_spreads_the_paths_better_than_random_mupaths():
    """The a-priori round is space filling: its largest gap is well below random μ-paths'."""
    shape, L = (128, 128), 13
    n = adaptive_budget(shape, 0.1, L)
    m_spread = _mask(select_mupaths(np.zeros(shape, bool), np.ones(shape), n, L, seed=0), shape)
    gaps = []
    for seed in range(5):
        m_rand = mupaths(shape, 0.1, L, seed)[0]
        gaps.append(ndimage.distance_transform_edt(~m_rand).max())
    gap_spread = ndimage.distance_transform_edt(~m_spread).max()
    assert gap_spread < 0.6 * min(gaps)


def test_activity_draws_the_paths():
    """Twice the activity in the right half: more of the paths go there (the floor keeps the left covered)."""
    shape = (96, 96)
    act = np.ones(shape)
    act[:, 48:] = 4.0
    m0 = _mask(select_mupaths(np.zeros(shape, bool), np.ones(shape), 20, 8, seed=0), shape)
    segs = select_mupaths(m0, act, 60, 8, seed=0)
    mid = segs[:, 1] + 4
    assert np.sum(mid >= 48) > 1.8 * np.sum(mid < 48) and np.sum(mid < 48) > 0


def test_travel_cost_keeps_a_round_near_the_stage():
    """Where the information is even (alpha = 0: no distance term), the move time decides."""
    shape = (100, 100)
    table = (np.array([1e-9, 1e-5]), np.array([0.0, 10.0]))     # moves cost a lot: 1 s per um
    free = select_mupaths(np.zeros(shape, bool), np.ones(shape), 15, 10, alpha=0.0, seed=0)
    kw = dict(origin_px=(0.0, 0.0), pixel_size_m=(1e-8, 1e-8), target_time_s=0.05, move_table=table, alpha=0.0)
    near = select_mupaths(np.zeros(shape, bool), np.ones(shape), 15, 10, seed=0, **kw)
    o = np.zeros(2)
    _, _, t_free = order_round(free, shape, (1e-6, 1e-6), o)
    _, _, t_near = order_round(near, shape, (1e-6, 1e-6), o)
    assert t_near < 0.7 * t_free
    none = select_mupaths(np.zeros(shape, bool), np.ones(shape), 15, 10, seed=0, travel_weight=0.0, **kw)
    assert np.hypot(*near[:, :2].T).mean() < 0.5 * np.hypot(*free[:, :2].T).mean()
    np.testing.assert_array_equal(none, free)          # weight 0: information alone


def test_order_round_is_a_permutation_from_the_origin():
    segs = select_mupaths(np.zeros((50, 50), bool), np.ones((50, 50)), 12, 5, seed=2)
    ordered, used, travel = order_round(segs, (50, 50), (1e-6, 1e-6), np.array([0.5e-6, 0.5e-6]))
    assert sorted(map(tuple, ordered)) == sorted(map(tuple, segs)) and travel > 0 and used


def test_plan_adaptive_is_a_scan_plan_of_the_fixed_budget():
    p = plan_pattern((128, 128), 2.5e-6, "adaptive", 0.1, seed=4)
    q = plan_scan((128, 128), 2.5e-6, "mupath", 0.1, seed=4)
    assert p.pattern == "adaptive" and p.n_targets == q.n_targets and p.fraction == pytest.approx(q.fraction)
    np.testing.assert_array_equal(_mask(p.segments, p.shape), p.mask)
    rk = p.rounds["round_of_target"]
    assert len(rk) == p.n_targets and np.all(np.diff(rk) >= 0)            # visited round after round
    assert list(np.bincount(rk)) == p.rounds["counts"] == round_schedule(p.n_targets)
    assert p.summary()["rounds"]["counts"] == p.rounds["counts"]
    np.testing.assert_array_equal(plan_pattern((128, 128), 2.5e-6, "adaptive", 0.1, seed=4).segments, p.segments)
    with pytest.raises(InputError, match="ordering"):
        plan_adaptive((64, 64), 1e-6, ordering="nearest")


def test_the_slope_estimate_defaults_to_the_rules_estimate():
    assert AdaptiveConfig(rule="std_slope").slope_estimator == "gmrf"
    assert AdaptiveConfig(rule="std_slope", slope_method="tps").slope_estimator == "tps"
    assert AdaptiveConfig(rule="erd").slope_estimator == "tps"


def test_each_rule_has_its_estimate():
    cfg = AdaptiveConfig()
    assert cfg.rule == DEFAULT_RULE and cfg.estimator == {"erd": "tps", "std_slope": "gmrf"}[DEFAULT_RULE]
    assert AdaptiveConfig(rule="std_slope").estimator == "gmrf" and AdaptiveConfig(rule="erd").estimator == "tps"
    assert AdaptiveConfig(rule="erd", estimate_method="gmrf").estimator == "gmrf"


def test_std_profile_recovers_a_std_that_depends_on_the_distance():
    m = np.zeros((60, 60), bool)
    m[::12, ::12] = True
    d = ndimage.distance_transform_edt(~m)
    rng = np.random.default_rng(0)
    sd = np.sqrt(d) * (1.0 + 0.1 * rng.standard_normal(d.shape))      # scattered about sqrt(d)
    d_tab, g_tab = std_profile(sd, d)
    assert np.all(np.diff(g_tab) >= 0) and d_tab[0] == pytest.approx(0.25)
    inner = d_tab < 0.8 * d.max()                                        # bins with many pixels
    np.testing.assert_allclose(g_tab[inner][4:], np.sqrt(d_tab[inner][4:]), rtol=0.1)


def test_std_draws_the_paths_and_the_proxy_lowers_it_near_planned_paths():
    shape = (96, 96)
    m0 = _mask(select_mupaths(np.zeros(shape, bool), np.ones(shape), 20, 8, seed=0), shape)
    d0 = ndimage.distance_transform_edt(~m0)
    sd = np.sqrt(d0)
    sd[:, 48:] *= 2.0                                  # twice as uncertain on the right
    segs = select_mupaths(m0, np.ones(shape), 60, 8, seed=0, std=sd, std_power=1.0, area_power=0.0)
    mid = segs[:, 1] + 4
    assert np.sum(mid >= 48) > 1.8 * np.sum(mid < 48) and np.sum(mid < 48) > 0
    # a block of planned μ-paths on the right, not yet in the std: the proxy lowers the std there
    planned = m0.copy()
    planned[50:90:4, 52:92] = True
    seen = select_mupaths(planned, np.ones(shape), 30, 8, seed=0, std=sd, std_distance_px=d0, std_power=1.0,
                          area_power=0.0)
    # the same std taken as if computed with the planned μ-paths: nothing lowered
    blind = select_mupaths(planned, np.ones(shape), 30, 8, seed=0, std=sd,
                           std_distance_px=ndimage.distance_transform_edt(~planned), std_power=1.0, area_power=0.0)

    def inside(s):
        return np.sum((s[:, 0] >= 50) & (s[:, 0] < 90) & (s[:, 1] + 4 >= 52) & (s[:, 1] + 4 < 92))
    assert inside(seen) < inside(blind)


def test_std_must_be_a_finite_map_of_the_mask():
    m = np.zeros((10, 10), bool)
    with pytest.raises(InputError, match="std"):
        select_mupaths(m, np.ones((10, 10)), 1, 3, std=np.full((10, 10), np.nan))
    with pytest.raises(InputError, match="std"):
        select_mupaths(m, np.ones((10, 10)), 1, 3, std=np.ones((9, 10)))


def test_path_slope_is_measured_along_each_path_whatever_the_order():
    rng = np.random.default_rng(3)
    cols = np.tile(np.arange(40.0), 3)
    target = np.repeat([4, 7, 9], 40)
    slopes = np.array([0.5, 2.0, 3.0])
    values = slopes[np.searchsorted([4, 7, 9], target)] * cols + 5.0 * target
    perm = rng.permutation(len(cols))                     # the samples need not come in path order
    slope, n_eff = path_slope(values[perm], cols[perm], target[perm], sigma_px=2.0)
    inner = (cols[perm] > 8) & (cols[perm] < 31)          # away from the ends of each path
    expect = slopes[np.searchsorted([4, 7, 9], target[perm])]
    np.testing.assert_allclose(slope[inner], expect[inner], rtol=1e-2)
    assert n_eff == pytest.approx(3 * 40 / (2 * np.sqrt(np.pi) * 2.0))
    with pytest.raises(InputError):
        path_slope(values, cols[:-1], target)


def _rows_of_paths(n=64, step=4):
    rows = np.repeat(np.arange(0, n, step), n).astype(float)
    return rows, np.tile(np.arange(n, dtype=float), n // step), np.repeat(np.arange(n // step), n)


def test_activity_test_accepts_a_featured_map_and_refuses_noise():
    """Estimates of the two halves that see the same features predict the other half's slopes;
    estimates of noise do not, and the one-sided 2-sigma test passes noise rarely."""
    rows, cols, target = _rows_of_paths()
    yy, xx = np.mgrid[0:64, 0:64]
    z = np.exp(-((xx - 20) ** 2 + (yy - 30) ** 2) / 40.0) + (xx > 44)      # a bump and a step
    v = z[rows.astype(int), cols.astype(int)]
    t = activity_test(np.array([z, z]), v, rows, cols, target, sigma_px=2.0)
    assert t["predictive"] and t["r"] > 3 * t["threshold"]
    passed = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        noise = rng.standard_normal(len(v))
        ests = rng.standard_normal((2, 64, 64))
        passed.append(activity_test(ests, noise, rows, cols, target)["predictive"])
    assert np.mean(passed) <= 0.1                         # the test's size is about 2 %
    first = split_halves(target)
    assert first.sum() == (~first).sum()                  # even and odd μ-paths
