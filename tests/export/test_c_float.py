"""The float export: compiled with cc -std=c99 -Wall -Wextra -Werror (and -pedantic), replayed
on QPs that `afmscan step --save-qp` logged and on the samples of afmscan's closed loop."""

import json

import numpy as np
from click.testing import CliRunner

from afmscan._shared.fileio import MANIFEST
from afmscan.cli import main
from afmscan.export.job import render_export
from afmscan.export.verify import run_replay

TOL = 1e-9          # of du_max: the target for the float export


def _cli(args):
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    return r


def test_replays_step_save_qp_to_1e9_of_du_max(tmp_path, cc, build):
    qp, out = tmp_path / "qp.npz", tmp_path / "exp"
    _cli(["step", "--amplitude", "20um", "--duration", "12ms", "--save-qp", str(qp)])
    _cli(["export", "--target", "c", "--out", str(out)])
    files = {p.name: p.read_text() for p in out.iterdir() if p.name != MANIFEST}
    assert set(files) == {"afmscan_mpc.h", "afmscan_mpc.c", "replay.c", "tables.json", "README.md"}
    d = np.load(qp)
    du = float(d["du_max"])
    # the export's tables are those of the logged QPs (same default tuning)
    doc = json.loads(files["tables.json"])
    np.testing.assert_array_equal(np.array(doc["mimo_qp"]["H"]), d["H"])
    np.testing.assert_array_equal(np.array(doc["mimo_qp"]["Phi"]), d["Phi"])
    exe = build(files, tmp_path / "b", cc)
    U, _ = run_replay(exe, "fgm", np.hstack([d["xi_e"], d["U0"]]))
    assert U.shape == d["U"].shape
    active = np.any(np.abs(d["U"]) >= du * (1 - 1e-12), axis=1)
    assert active.any() and not active.all()                 # both kinds of QP are replayed
    assert np.max(np.abs(U - d["U"])) <= TOL * du
    # the replay really iterates: its U is not its input U0
    assert np.max(np.abs(U - d["U0"])) > 1e3 * TOL * du


def test_step_matches_closed_loop_sample_by_sample(tmp_path, cc, build, controller, loop_with_dropout):
    """afmscan_step on the loop's measured y and references r gives the loop's u, xi, U0, U,
    through a sensor dropout that the innovation gate must hold out."""
    log = loop_with_dropout
    files, t = render_export(controller)
    exe = build(files, tmp_path / "b", cc)
    out, _ = run_replay(exe, "step", np.hstack([log["y"], log["r"]]))
    m, nx, nu = t.m, t.nx, t.nu
    u, xi, U0, U = out[:, :m], out[:, m:m + nx], out[:, m + nx:m + nx + nu], out[:, m + nx + nu:]
    du = t.du_max_V
    assert np.max(np.abs(u - log["u"])) <= TOL * du
    assert np.max(np.abs(np.diff(np.vstack([np.zeros(m), u]), axis=0) - log["du"])) <= TOL * du
    assert np.max(np.abs(U - log["U"])) <= TOL * du
    assert np.max(np.abs(U0 - log["U0"])) <= TOL * du
    assert np.max(np.abs(xi - log["xi"])) <= 1e-9 * np.max(np.abs(log["xi"]))
    # the dropout really was gated: the disturbance estimate did not follow y to zero
    assert np.all(np.abs(log["y"][200:250]) < 0.05) and np.max(np.abs(np.diff(log["dhat"][199:251], axis=0))) < 1e-3


def test_other_tunings_export(tmp_path, cc, build, stage_model):
    """Any MPCConfig exports: output weighting, N = 8, J = 10, early exit and cold start."""
    from afmscan.control import MPCConfig, design_controller
    from afmscan.sim.closed_loop import simulate
    from afmscan.sim.qp_log import qp_log_arrays
    from afmscan.stage.truth import truth_plant

    cfg = MPCConfig(horizon=8, weighting="output", gamma=0.06, J_max=10, fgm_tol_V=1e-5, warm_start=False)
    ctrl = design_controller(stage_model, cfg)
    r = np.repeat(np.array([[15e-6, -10e-6], [2e-6, 1e-6]]), 150, axis=0)
    res = simulate(ctrl, truth_plant(stage_model), r, seed=1, log_qp=True)
    d = qp_log_arrays(ctrl, res)
    files, t = render_export(ctrl)
    assert t.nu == 16
    exe = build(files, tmp_path / "b", cc)
    U, _ = run_replay(exe, "fgm", np.hstack([d["xi_e"], d["U0"]]))
    assert np.max(np.abs(U - d["U"])) <= TOL * t.du_max_V
    assert (res.iterations < 10).any()                      # the early exit is exercised
    out, _ = run_replay(exe, "step", np.hstack([res.y_V, res.r_V]))
    assert np.max(np.abs(out[:, :2] - res.u_V)) <= TOL * t.du_max_V


def test_sizes_and_memory_agree_with_the_compiler(tmp_path, cc, build, controller):
    from afmscan.export.cost import memory_bytes

    for fixed in (None, "Q3.28"):
        files, t = render_export(controller, fixed)
        exe = build(files, tmp_path / str(fixed), cc)
        info, _ = run_replay(exe, "info", np.zeros((0, 1)))
        ny, n, nx, nu, J, fx, state, tables = info[0].astype(int)
        assert (ny, n, nx, nu, J, fx) == (t.m, t.N, t.nx, t.nu, t.J_max, int(fixed is not None))
        mem = memory_bytes(t)
        assert (state, tables) == (mem["state"], mem["tables"])


def test_double_literals_round_trip_through_the_compiler(tmp_path, cc):
    import subprocess

    from afmscan.export.c_source import c_double

    rng = np.random.default_rng(0)
    xs = np.concatenate([rng.standard_normal(40) * 10.0 ** rng.integers(-300, 300, 40),
                         [5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, -0.0, 1.0, 0.1, 1e16, 2.0 ** 52 + 1]])
    src = tmp_path / "lit.c"
    src.write_text("#include <stdio.h>\nstatic const double X[] = {" + ", ".join(c_double(x) for x in xs) +
                   "};\nint main(void) { unsigned i; for (i = 0; i < sizeof X / sizeof X[0]; ++i) "
                   "printf(\"%.17g\\n\", X[i]); return 0; }\n")
    subprocess.run([cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", str(src), "-o", str(tmp_path / "lit")],
                   check=True)
    back = np.array([float(v) for v in subprocess.run([str(tmp_path / "lit")], capture_output=True, text=True,
                                                        check=True).stdout.split()])
    np.testing.assert_array_equal(back, xs)
    assert all(np.signbit(back) == np.signbit(xs))


def test_export_is_deterministic_and_force_replaces(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    _cli(["export", "--out", str(a), "--horizon", "8"])
    _cli(["export", "--out", str(b), "--horizon", "8"])
    for p in a.iterdir():
        assert p.read_bytes() == (b / p.name).read_bytes(), p.name
    _cli(["export", "--out", str(a), "--horizon", "10", "--force"])
    assert "AFMSCAN_N          10 " in (a / "afmscan_mpc.h").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]          # no temporaries left


def test_verify_option_reports_figures(tmp_path, cc):
    r = _cli(["export", "--out", str(tmp_path / "v"), "--verify", "--json"])
    v = json.loads(r.output)["verification"]
    assert v["fgm_max_abs_error_over_du_max"] <= TOL
    assert v["step"]["u_max_abs_error_over_du_max"] <= TOL
    assert v["timing"]["c_step_us"] > 0 and v["timing"]["numba_closed_loop_sample_us"] > 0
    assert "Measured at export time" in (tmp_path / "v" / "README.md").read_text()


def test_verify_without_a_compiler_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-afmscan")
    r = CliRunner().invoke(main, ["export", "--out", str(tmp_path / "v"), "--verify"])
    assert r.exit_code == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "C compiler" in err[0]
    assert not (tmp_path / "v").exists()


def test_gate_off_exports(tmp_path, cc, build, stage_model):
    """An innovation gate of inf (the gate off) is a valid design: HUGE_VAL in C, text in JSON."""
    from afmscan.control import MPCConfig, design_controller
    from afmscan.control.estimator import EstimatorConfig

    ctrl = design_controller(stage_model, MPCConfig(horizon=6, weighting="output", gamma=0.06, J_max=5,
                                                    estimator=EstimatorConfig(innovation_gate_V=float("inf"))))
    files, t = render_export(ctrl)
    assert "HUGE_VAL" in files["afmscan_mpc.c"]
    assert json.loads(files["tables.json"])["axes"][0]["estimator"]["innovation_gate_V"] is None
    exe = build(files, tmp_path / "b", cc)
    from afmscan.export.verify import closed_loop_log

    log = closed_loop_log(ctrl, np.repeat(np.array([[20e-6, -20e-6]]), 100, axis=0))
    y = log["y"].copy()
    y[40:45] = 0.0                                              # a dropout the gate would have held out
    from afmscan.sim.closed_loop import run_arrays
    from afmscan.sim.packing import initial_state, pack_loop
    from afmscan.stage.truth import truth_plant

    # afmscan's loop on the same measurements: replay them through a truth plant whose sensor
    # reads what we feed (gain 0 and the measured value as noise)
    arrays = pack_loop(ctrl, truth_plant(stage_model), "mpc")
    ref = run_arrays(arrays, initial_state(arrays), log["r"], np.zeros_like(y), y, backend="numpy",
                     sensor_gain=np.zeros_like(y))
    out, _ = run_replay(exe, "step", np.hstack([y, log["r"]]))
    assert np.max(np.abs(out[:, :2] - ref["u"])) <= TOL * t.du_max_V
    assert np.max(np.abs(np.diff(ref["dhat"][39:46], axis=0))) > 0.1          # not gated: dhat jumps
