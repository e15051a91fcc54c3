"""The trace's z-drift correction (afmscan.recon.path_drift): an injected drift is recovered, the
gate keeps it on drifting data and refuses it on drift-free data."""
import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.recon.auto import is_trace
from afmscan.recon.path_drift import correct_trace_drift, estimate_trace_drift

N = 64
SPEED_PX_S = 200.0
WALK_M_PER_SQRT_S = 0.7e-9          # npxy100a-2019's random walk
NOISE_M = 0.05e-9


def crossed_serpentine(n=N, gap=4):
    """Rows every ``gap`` px, then the same serpentine transposed and reversed: one trace of 1-px
    steps, its second half crossing the first at every row/column intersection."""
    pts = []
    for i, row in enumerate(range(1, n - 1, gap)):
        cs = np.arange(1, n - 1) if i % 2 == 0 else np.arange(n - 2, 0, -1)
        pts.append(np.column_stack([np.full(cs.size, row), cs]))
        if row + gap < n - 1:
            pts.append(np.column_stack([np.arange(row + 1, row + gap), np.full(gap - 1, cs[-1])]))
    a = np.vstack(pts).astype(float)
    rc = np.vstack([a, a[:, ::-1][::-1]])
    keep = np.unique(rc[:, 0] * n + rc[:, 1], return_index=True)[1]      # one sample per pixel, as a scan bins
    rc = rc[np.sort(keep)]
    return rc[:, 0], rc[:, 1], np.arange(len(rc)) / SPEED_PX_S


@pytest.fixture(scope="module")
def trace():
    r, c, t = crossed_serpentine()
    rng = np.random.default_rng(1)
    walk = np.cumsum(rng.standard_normal(len(t))) * WALK_M_PER_SQRT_S * np.sqrt(1 / SPEED_PX_S)
    return {"r": r, "c": c, "t": t, "surface": 1e-9 * (np.sin(c / 5) + np.cos(r / 7)),
            "walk": walk - walk.mean(), "noise": NOISE_M * rng.standard_normal(len(t))}


def test_trace_is_a_trace(trace):
    assert is_trace(trace["r"], trace["c"])


def test_recovers_injected_drift(trace):
    h = trace["surface"] + trace["walk"] + trace["noise"]
    est = estimate_trace_drift(h, trace["r"], trace["c"], trace["t"])
    err = est.at(trace["t"]) - trace["walk"]
    # the drift is ~10x the noise: at least 90 % of its variance recovered
    assert np.std(err) < np.sqrt(0.1) * np.std(trace["walk"])
    assert est.n_pairs > 0


def test_gate_keeps_correction_on_drift(trace):
    h = trace["surface"] + trace["walk"] + trace["noise"]
    res = correct_trace_drift(h, trace["r"], trace["c"], trace["t"], (N, N))
    assert res.applied
    assert all(b < a for a, b in zip(res.heldout_rms_raw_m, res.heldout_rms_corrected_m))
    before = np.std(h - trace["surface"])
    after = np.std(res.heights_m - trace["surface"])
    assert after < 0.5 * before


@pytest.mark.parametrize("surface", ["smooth", "steps"])
def test_gate_refuses_without_drift(trace, surface):
    z = trace["surface"] if surface == "smooth" else 1e-9 * ((trace["c"] // 6) % 2)
    h = z + trace["noise"]
    res = correct_trace_drift(h, trace["r"], trace["c"], trace["t"], (N, N))
    assert not res.applied
    np.testing.assert_array_equal(res.heights_m, h)


def test_bad_input():
    with pytest.raises(InputError, match="one length"):
        estimate_trace_drift(np.zeros(10), np.zeros(10), np.zeros(9), np.zeros(10))
    with pytest.raises(InputError, match="knot_s"):
        estimate_trace_drift(np.zeros(10), np.arange(10.0), np.zeros(10), np.arange(10.0), knot_s=0)
    with pytest.raises(InputError, match="folds"):
        correct_trace_drift(np.zeros(10), np.arange(10.0), np.zeros(10), np.arange(10.0), (10, 1), folds=0)


def _serpentine(n=N, gap=3):
    """Rows every ``gap`` px joined at alternate ends: passes that never cross."""
    pts = []
    for i, row in enumerate(range(1, n - 1, gap)):
        cs = np.arange(1, n - 1) if i % 2 == 0 else np.arange(n - 2, 0, -1)
        pts.append(np.column_stack([np.full(cs.size, row), cs]))
    a = np.vstack(pts).astype(float)
    return a[:, 0], a[:, 1], np.arange(len(a)) / SPEED_PX_S


def test_the_pair_radius_widens_to_the_neighbouring_pass(monkeypatch):
    # passes 3 px apart, radius 1.5 px: no pair at 1.5 or 2.25 px, the neighbouring pass at 3.375
    from afmscan.recon import path_drift

    r, c, t = _serpentine()
    drift = 2e-9 * np.sin(t / 2.0)          # slow against a pass (0.3 s): seen through pass-to-pass pairs
    h = 1e-9 * np.sin(c / 9) + drift
    est = estimate_trace_drift(h, r, c, t, radius_px=1.5)
    assert est.radius_px == pytest.approx(1.5 * path_drift.WIDEN_FACTOR ** 2) and est.n_pairs > 0
    # pass-to-pass pairs only see the drift's change over a pass or two (no crossings tie distant
    # times), so part of it is lost; without the widening all of it is (est0 below)
    assert np.std(est.at(t) - (drift - drift.mean())) < 0.5 * np.std(drift)
    monkeypatch.setattr(path_drift, "MAX_WIDEN", 0)        # without widening: no pair, no drift
    est0 = estimate_trace_drift(h, r, c, t, radius_px=1.5)
    assert est0.n_pairs == 0 and not np.any(est0.knot_m) and est0.radius_px == 1.5


def single_sweep(n=N, gap=4):
    """A serpentine that sweeps the field once, rows every ``gap`` px (a zigzag's shape): passes meet
    only their neighbours, never an earlier part of the trace."""
    return _serpentine(n, gap)


def test_steady_rate_is_not_shrunk_on_a_single_sweep():
    # npxy100a-2019's drift, a rate (here 10x its 70 pm/s) plus the random walk, on a 20 s sweep over
    # a surface that varies along the rows only (a function of the row is a function of time on a
    # single sweep). The rate shows as a tilt along the slow axis, which a random-walk penalty on the
    # raw differences shrinks and one about their mean leaves alone: about half the error (0.13 ->
    # 0.05 of the drift's rms at seeds 2-4; asserted with margin)
    r, c, t = single_sweep(128)
    rng = np.random.default_rng(3)
    walk = np.cumsum(rng.standard_normal(len(t))) * WALK_M_PER_SQRT_S * np.sqrt(1 / SPEED_PX_S)
    drift = 0.7e-9 * (t - t.mean()) + walk - walk.mean()
    h = 1e-9 * np.sin(c / 5) + drift + NOISE_M * rng.standard_normal(len(t))
    errs = {}
    for free in (False, True):
        est = estimate_trace_drift(h, r, c, t, radius_px=5, free_rate=free).at(t)
        errs[free] = np.std(est - est.mean() - (drift - drift.mean()))
    assert errs[True] < 0.7 * errs[False]
    assert errs[True] < 0.1 * np.std(drift)
