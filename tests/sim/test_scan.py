import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.control import design_controller
from afmscan.plan.planner import plan_scan
from afmscan.sim.predict import predict_times
from afmscan.sim.raster import simulate_raster
from afmscan.sim.scan import STATES, ScanTiming, simulate_scan
from afmscan.stage.truth import TruthConfig, truth_plant


@pytest.fixture(scope="module")
def loop(stage_model):
    return design_controller(stage_model), truth_plant(stage_model)


def _grating(n, period):
    yy, xx = np.mgrid[0:n, 0:n]
    return 20e-9 * ((np.sin(2 * np.pi * xx / period) > 0) & (np.sin(2 * np.pi * yy / period) > 0))


@pytest.mark.parametrize("pattern", ["mupath", "random"])
def test_scan_times_add_up_and_heights_are_right(loop, pattern):
    ctrl, truth = loop
    z = _grating(64, 16)
    plan = plan_scan((64, 64), 1.25e-6, pattern, 0.1, seed=0)
    res = simulate_scan(plan, z, ctrl, truth, seed=0)
    t = res.times_s
    assert t["total"] == pytest.approx(sum(t[k] for k in STATES))
    assert t["total"] == pytest.approx(res.stats["samples"] * ctrl.model.Ts_s)
    assert len(res.lost_targets) == 0
    s = res.samples
    assert len(s["row"]) >= 0.9 * plan.mask.sum()
    # the measured heights are the specimen's where the stage really was
    ri, ci = np.rint(s["true_row"]).astype(int), np.rint(s["true_col"]).astype(int)
    inner = (np.abs(s["true_col"] - ci) < 0.3) & (np.abs(s["true_row"] - ri) < 0.3)
    err = s["height_m"][inner] - z[ri[inner], ci[inner]]
    assert np.median(np.abs(err)) < 1e-9
    # and the recorded positions are close to the true ones (sensor noise, 1 nm = 0.05 px)
    assert np.median(np.hypot(s["row"] - s["true_row"], s["col"] - s["true_col"])) < 0.2
    # the prediction agrees with the simulation
    pred = predict_times(plan, ctrl, truth)
    assert pred["total"] == pytest.approx(t["total"], rel=0.05)


@pytest.mark.parametrize("pattern", ["mupath", "random"])
def test_trajectory_carries_the_scan_state(loop, pattern):
    """Undecimated, the samples in each state add up to that state's time, in the order of a target's visit."""
    ctrl, truth = loop
    plan = plan_scan((32, 32), 1e-6, pattern, 0.05, seed=2)
    res = simulate_scan(plan, _grating(32, 8), ctrl, truth, seed=0, decimate=1)
    st = res.trajectory["state"]
    assert st.dtype == np.int8 and len(st) == len(res.trajectory["t_s"]) == res.stats["samples"]
    for i, name in enumerate(STATES):
        assert np.sum(st == i) * ctrl.model.Ts_s == pytest.approx(res.times_s[name], abs=1e-12), name
    runs = st[np.r_[True, st[1:] != st[:-1]]]                      # one entry per run of a state
    assert list(runs[:5]) == [STATES.index(k) for k in ("move", "engage", "prescan", "scan", "tipup")]
    assert len(runs) == 5 * plan.n_targets


def test_raster_trajectory_has_the_controls(loop):
    ctrl, truth = loop
    r = simulate_raster(_grating(16, 8), (0.5e-6, 0.5e-6), ctrl, truth, line_rate_Hz=50.0)
    tr = r.trajectory
    n = len(tr["t_s"])
    for k in ("u_V", "du_V", "dhat_V", "active"):
        assert tr[k].shape == (n, 2), k
    assert np.all(tr["state"] == STATES.index("scan")) and np.abs(tr["u_V"]).max() > 0


def test_scan_seeded_repeatable(loop):
    ctrl, truth = loop
    z = _grating(32, 8)
    plan = plan_scan((32, 32), 1e-6, "mupath", 0.15, seed=1)
    a = simulate_scan(plan, z, ctrl, truth, seed=4)
    b = simulate_scan(plan, z, ctrl, truth, seed=4)
    for k in a.samples:
        np.testing.assert_array_equal(a.samples[k], b.samples[k])
    assert a.times_s == b.times_s


def test_unsettled_targets_are_reported(stage_model):
    """A stage much slower than its model: moves time out, and the run says which."""
    ctrl = design_controller(stage_model)
    truth = truth_plant(stage_model, TruthConfig(extra_delay_samples=12))
    plan = plan_scan((32, 32), 1e-6, "random", 0.02, seed=0)
    res = simulate_scan(plan, np.zeros((32, 32)), ctrl, truth, ScanTiming(move_timeout_s=0.01), seed=0)
    assert res.stats["n_lost"] == len(res.lost_targets) > 0
    assert len(res.samples["row"]) == plan.n_targets - len(res.lost_targets)


def test_scan_rejects_mismatched_specimen(loop):
    ctrl, truth = loop
    plan = plan_scan((32, 32), 1e-6, "random", 0.1)
    with pytest.raises(ValueError, match="does not match"):
        simulate_scan(plan, np.zeros((16, 16)), ctrl, truth)
    with pytest.raises(ValueError, match="NaN"):
        simulate_scan(plan, np.full((32, 32), np.nan), ctrl, truth)


def test_raster_shows_distortion_when_fast(loop):
    ctrl, truth = loop
    z = _grating(32, 8)
    slow = simulate_raster(z, (1e-6, 1e-6), ctrl, truth, line_rate_Hz=5.0)
    fast = simulate_raster(z, (1e-6, 1e-6), ctrl, truth, line_rate_Hz=400.0)
    assert slow.time_s == pytest.approx(32 / 5.0)
    assert fast.tracking_error_rms_m > 5 * slow.tracking_error_rms_m
    e_slow = np.sqrt(np.mean((slow.image_m - z) ** 2))
    e_fast = np.sqrt(np.mean((fast.image_m - z) ** 2))
    assert e_slow < 2e-9 < e_fast


def test_scan_cli(tmp_path):
    spec = tmp_path / "z.npy"
    np.save(spec, _grating(64, 16))
    out = tmp_path / "s.csv"
    r = CliRunner().invoke(main, ["scan", "--specimen", str(spec), "--shape", "64x64", "--size", "1.25um",
                                  "--samples", str(out), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    for k in ("fraction", "n_targets", "raster_time_s"):
        assert k in d
    assert set(d["times_s"]) == {"move", "engage", "prescan", "scan", "tipup", "total"}
    assert d["speed_up"] > 1
    header = out.read_text().splitlines()[0].split(",")
    assert header[:3] == ["row", "col", "height"]
    r2 = CliRunner().invoke(main, ["scan", "--specimen", str(spec), "--shape", "64x64", "--samples", str(out)])
    assert r2.exit_code == 2 and "exists" in r2.output


def test_bench_scan_hardware_case(stage_model):
    """The 512 px / 5 um / 10 % μ-path case: the breakdown adds up and beats the instrument's 34 s."""
    from afmscan.bench.scan_bench import bench_scan

    r = bench_scan(stage_model)
    assert r["n_targets"] == 514 and abs(r["fraction"] - 0.1) < 1e-3
    assert r["times_s"]["scan"] > r["times_s"]["move"]
    assert r["times_s"]["total"] < r["hardware_total_s"]
    assert r["raster_time_s"] == 512.0 and r["n_lost"] == 0
    assert r["instrument"] == "npxy100a-2019"


def test_bench_scan_instrument_sets_the_timing(stage_model):
    """``instrument``: the ideal profile's state machine moves and lifts faster than the calibrated one
    (2.3 / 0.25 s against 3.9 / 0.48 s on the instrument), with the same plan and scan."""
    from afmscan.bench.scan_bench import bench_scan

    cal, ideal = bench_scan(stage_model), bench_scan(stage_model, instrument="ideal")
    assert ideal["instrument"] == "ideal" and ideal["n_targets"] == cal["n_targets"]
    assert ideal["times_s"]["move"] < cal["times_s"]["move"]
    assert ideal["times_s"]["tipup"] < cal["times_s"]["tipup"]


def _scan_json(spec, *extra):
    r = CliRunner().invoke(main, ["scan", "--specimen", str(spec), "--shape", "64x64", "--size", "1.25um", "--json",
                                  "--no-progress", *extra])
    assert r.exit_code == 0, r.output
    return json.loads(r.output)


def test_scan_instrument_ideal_is_the_earlier_scan(tmp_path, stage_model, loop):
    """``--instrument ideal``: the library's run on that profile, and the simulation as it was before
    profiles (default timing, no height errors), bit for bit."""
    from afmscan.io.read import read_specimen
    from afmscan.sim.jobs import scan_job

    spec = tmp_path / "z.npy"
    np.save(spec, _grating(64, 16))
    d = _scan_json(spec, "--instrument", "ideal")
    assert d["instrument"]["name"] == "ideal"
    sp = read_specimen(spec, size_m=1.25e-6)
    plan, res, out = scan_job(stage_model, sp, (64, 64), instrument="ideal")
    assert d["times_s"] == out["times_s"] and d["n_samples"] == out["n_samples"]
    ctrl, truth = loop
    old = simulate_scan(plan, sp.resampled((64, 64)).z_m, ctrl, truth, ScanTiming(), "mpc", 0)
    assert old.times_s == res.times_s
    np.testing.assert_array_equal(old.samples["height_m"], res.samples["height_m"])


def test_scan_and_plan_on_the_default_instrument(tmp_path, stage_model):
    """The default profile's state machine (engage, tip-up, the move's overhead) in the scan and in
    the plan's prediction; the prediction still agrees with the simulation."""
    from afmscan.sim.instrument import load_instrument
    from afmscan.sim.jobs import plan_job

    spec = tmp_path / "z.npy"
    np.save(spec, _grating(64, 16))
    inst = load_instrument()
    d = _scan_json(spec)
    ideal = _scan_json(spec, "--instrument", "ideal")
    Ts, n = stage_model.Ts_s, d["n_targets"]
    assert d["instrument"]["name"] == inst.name and n == ideal["n_targets"]
    for k, s in (("engage", inst.timing.engage_s), ("tipup", inst.timing.tipup_s)):
        assert d["times_s"][k] == pytest.approx(n * round(s / Ts) * Ts)
        assert d["times_s"][k] != ideal["times_s"][k]
    over = n * round(inst.timing.move_overhead_s / Ts) * Ts
    assert d["times_s"]["move"] - ideal["times_s"]["move"] == pytest.approx(over, rel=0.1)
    _, p_def = plan_job(stage_model, (64, 64), 1.25e-6)
    _, p_ideal = plan_job(stage_model, (64, 64), 1.25e-6, instrument="ideal")
    assert p_def["instrument"]["name"] == inst.name
    assert p_def["times_s"]["move"] - p_ideal["times_s"]["move"] == pytest.approx(over)
    assert p_def["times_s"]["total"] == pytest.approx(d["times_s"]["total"], rel=0.05)
    r = CliRunner().invoke(main, ["plan", "--shape", "64x64", "--size", "1.25um", "--instrument", "ideal", "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["times_s"] == p_ideal["times_s"]
    r = CliRunner().invoke(main, ["scan", "--specimen", str(spec), "--instrument", "nothere.toml"])
    assert r.exit_code == 2 and "nothere.toml" in r.output and len(r.output.strip().splitlines()) == 1


def test_scan_takes_the_specimens_grid_without_shape(tmp_path):
    """``scan --specimen`` with no ``--shape`` scans the file's own grid, as ``image`` does (it took
    512x512 before and reported "10.0 % of 512x512 px" for a 48 px file)."""
    spec = tmp_path / "z.npy"
    np.save(spec, _grating(48, 16)[:, :40])
    r = CliRunner().invoke(main, ["scan", "--specimen", str(spec), "--size", "1um", "--json", "--no-progress"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["shape"] == [48, 40]
    r = CliRunner().invoke(main, ["scan", "--specimen", str(spec), "--size", "1um", "--no-progress"])
    assert "of 48x40 px" in r.output
