"""Table I machinery: explicit-weight design, exact closed loop, sweep, cache, CLI."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan._shared.sweeps import SweepRunner, case_key
from afmscan.cli import main
from afmscan.control import MPCConfig, design_controller
from afmscan.control.mpc import axis_weights
from afmscan.control.mpc import design_controller_with_weights
from afmscan.studies.tables import table_csv, table_markdown
from afmscan.studies.tuning import tune_table
from afmscan.sim.qp_accuracy import simulate_exact
from afmscan.sim.closed_loop import simulate
from afmscan.sim.step import step_setpoints
from afmscan.stage.truth import truth_plant


@pytest.fixture(scope="module")
def truth(stage_model):
    return truth_plant(stage_model)


def test_explicit_weights_reproduce_design_controller(stage_model):
    cfg = MPCConfig(horizon=8, weighting="output", gamma=0.2)
    ref = design_controller(stage_model, cfg)
    Qs = [axis_weights(a, cfg)[0] for a in stage_model.axes]
    got = design_controller_with_weights(stage_model, Qs, [0.2, 0.2], cfg)
    for a, b in zip(ref.axes, got.axes):
        np.testing.assert_array_equal(a.H, b.H)
        np.testing.assert_array_equal(a.Phi, b.Phi)
        np.testing.assert_array_equal(a.K, b.K)
    assert got.kappa == ref.kappa
    with pytest.raises(ValueError, match="state weight"):
        design_controller_with_weights(stage_model, [np.eye(3)] * 2, [1, 1], cfg)


def test_exact_loop_matches_the_fgm_loop_when_the_fgm_converges(stage_model, truth):
    ctrl = design_controller(stage_model, MPCConfig(horizon=8, weighting="output", gamma=1.0, J_max=3000))
    r = step_setpoints(stage_model, 3e-6, ("x", "y"), 0.004)
    ex = simulate_exact(ctrl, truth, r, seed=3, log_qp=True)
    fg = simulate(ctrl, truth, r, seed=3)
    assert np.max(np.abs(ex.y_V - fg.y_V)) < 1e-9
    assert np.max(np.abs(ex.du_V - fg.du_V)) < 1e-9
    assert ex.qp["U"].shape == (len(r), 2, 8) and ex.active.any()


def test_kappa_trend_on_a_small_sweep(stage_model, truth):
    res = tune_table(stage_model, truth, (6, 10), (0.3, 3.0), "output", duration_s=0.012)
    rows = res["rows"]
    assert len(rows) == 4
    k = {(r["N"], r["gamma"]): r["kappa"] for r in rows}
    assert k[(6, 0.3)] < k[(10, 0.3)] and k[(6, 3.0)] < k[(10, 3.0)]      # grows with N
    assert k[(6, 0.3)] > k[(6, 3.0)] and k[(10, 0.3)] > k[(10, 3.0)]      # falls with gamma
    assert res["summary"]["kappa_increases_with_N"] and res["summary"]["kappa_decreases_with_gamma"]
    for r in rows:
        assert set(r["settle_time_s"]) == {"x", "y"}
        assert r["kappa_preconditioned"] <= r["kappa"] * (1 + 1e-6)
        e = r["fgm"]["qp_error"]
        assert 0 <= e["p50"] <= e["p99"] <= e["max"]
        assert r["fgm"]["converged"] == (e["p99"] <= 1e-2 and r["fgm"]["qp_cost_gap"]["p99"] <= 1e-3)
    # the FGM's J = 20 error grows with kappa at fixed gamma (N 6 -> 10)
    err = {(r["N"], r["gamma"]): r["fgm"]["qp_error"]["p99"] for r in rows}
    assert err[(6, 0.3)] < err[(10, 0.3)]
    md = table_markdown(rows)
    assert md.count("\n") == 2 + len(rows)
    assert table_csv(rows).splitlines()[0].startswith("N,gamma,weighting,settle_x_s")


def _square(case):
    return {"y": case["x"] ** 2}


def test_cache_hit_on_rerun(tmp_path):
    calls = []

    def fn(case):
        calls.append(case["x"])
        return {"y": case["x"] ** 2, "arr": np.arange(2)}

    cases = [{"x": 1}, {"x": 2}, {"x": 3}]
    run = SweepRunner(tmp_path, "synchronous", progress=False)
    first = run(fn, cases, key_extra={"model": "m1"})
    assert run.last_stats["computed"] == 3 and run.last_stats["cached"] == 0
    second = run(fn, cases, key_extra={"model": "m1"})
    assert run.last_stats["cached"] == 3 and run.last_stats["computed"] == 0
    assert first == second == [{"y": 1, "arr": [0, 1]}, {"y": 4, "arr": [0, 1]}, {"y": 9, "arr": [0, 1]}]
    assert calls == [1, 2, 3]
    run(fn, cases[:1], key_extra={"model": "m2"})                 # another model: recomputed
    assert run.last_stats["computed"] == 1 and calls == [1, 2, 3, 1]
    assert case_key({"a": 1, "b": 2}) == case_key({"b": 2, "a": 1})


def test_tiny_local_dask_cluster(tmp_path):
    run = SweepRunner(tmp_path, None, n_workers=1, progress=False)
    out = run(_square, [{"x": 2}, {"x": 5}], key_extra={"v": 1})
    assert out == [{"y": 4}, {"y": 25}]
    assert run.last_stats["scheduler"] == "local" and run.last_stats["computed"] == 2


def test_cli_tune_json_keys_and_cache(tmp_path):
    cli = CliRunner()
    args = ["tune", "--weighting", "output", "--horizons", "6", "--weights", "0.5,2", "--duration", "8ms",
            "--scheduler", "synchronous",
            "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "out"), "--quiet", "--json"]
    r = cli.invoke(main, args)
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert len(d["rows"]) == 2
    for row in d["rows"]:
        for key in ("N", "gamma", "kappa", "settle_time_s", "kappa_preconditioned", "fgm"):
            assert key in row
        assert set(row["settle_time_s"]) == {"x", "y"}
    assert d["cache"]["computed"] == 2
    for ext in ("json", "md", "csv"):
        assert (tmp_path / "out" / f"tune-output.{ext}").is_file()
    refused = cli.invoke(main, args)                 # the tables exist: not overwritten without --force
    assert refused.exit_code == 2 and "--force" in refused.output
    r2 = cli.invoke(main, args + ["--force"])
    assert json.loads(r2.output)["cache"]["cached"] == 2


def test_cli_tune_bad_input_is_one_line_exit_2():
    r = CliRunner().invoke(main, ["tune", "--weights", "-1", "--scheduler", "synchronous"])
    assert r.exit_code == 2
    assert "gamma" in r.output and "Traceback" not in r.output
