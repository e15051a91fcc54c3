import json

import numpy as np
from click.testing import CliRunner

from afmscan.cli import main


def _run(args):
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    return r


def test_step_json_keys_and_contrast():
    """The default settles 8 um fast and reports the FGM's error against the exact QP during
    the transient; the contrast of Figs. 6-7 is at --tuning paper-contrast."""
    mpc = json.loads(_run(["step", "--amplitude", "8um", "--controller", "mpc", "--json"]).output)
    lin = json.loads(_run(["step", "--amplitude", "8um", "--controller", "linear", "--json"]).output)
    for d in (mpc, lin):
        for key in ("settle_time_s", "stable", "kappa", "constraint_active_fraction", "peak_du_V"):
            assert key in d
        assert set(d["settle_time_s"]) == {"x", "y"}
    assert mpc["stable"] and lin["stable"] and mpc["horizon"] == 4
    assert all(0 < t < 5e-3 for t in mpc["settle_time_s"].values())
    fe = mpc["fgm_vs_exact"]
    assert fe["qp"]["n_qp"] == 750 and fe["qp"]["error"]["p99"] <= 1e-2 and fe["qp"]["cost_gap"]["p99"] <= 1e-3
    assert 0 < fe["transient_s"] < 5e-3 and fe["qp_transient"]["n_qp"] == round(fe["transient_s"] / 40e-6) + 1
    assert fe["qp_transient"]["error"]["max"] <= 1e-2 and fe["max_output_deviation_rel"] < 1e-3
    assert "fgm_vs_exact" not in lin
    pc = ["--tuning", "paper-contrast"]
    mpc = json.loads(_run(["step", "--amplitude", "8um", "--json"] + pc).output)
    lin = json.loads(_run(["step", "--amplitude", "8um", "--controller", "linear", "--json"] + pc).output)
    assert mpc["stable"] and not lin["stable"] and mpc["J_max"] == 1715 and mpc["horizon"] == 12
    assert all(0 < t < 6e-3 for t in mpc["settle_time_s"].values())      # the paper: 4.7-5.1 ms
    assert lin["settle_time_s"] == {"x": None, "y": None}
    assert max(mpc["peak_du_V"].values()) <= 0.198 + 1e-12
    assert 0 < mpc["constraint_active_fraction"] < 0.5
    assert mpc["fgm_vs_exact"]["qp"]["error"]["max"] <= 1e-2


def test_tuning_option_everywhere_and_bad_names(tmp_path):
    d = json.loads(_run(["step", "--amplitude", "1um", "--duration", "4ms", "--tuning", "paper-table1",
                         "--j-max", "30", "--json"]).output)
    assert (d["horizon"], d["J_max"]) == (12, 30)
    r = CliRunner().invoke(main, ["step", "--tuning", "fast"])
    assert r.exit_code == 2 and "unknown tuning 'fast'" in r.output and "paper-contrast" in r.output
    for cmd in (["plan", "--shape", "32x32"], ["scan", "--specimen", "x.npy"], ["image", "x.png"],
                ["compare", "x.png", "--out", "c"],
                ["bench", "control"], ["bench", "scan"], ["bench", "faults"]):
        r = CliRunner().invoke(main, cmd + ["--tuning", "fast"])
        assert r.exit_code == 2, (cmd, r.output)
        assert "unknown tuning" in r.output, r.output          # checked before any file is read


def test_step_single_axis_and_units():
    d = json.loads(_run(["step", "--amplitude", "500nm", "--axis", "y", "--json"]).output)
    assert d["axes"] == ["y"] and list(d["settle_time_s"]) == ["y"]


def test_step_plot_and_qp_log_replay(tmp_path):
    """The saved QPs let an outside tool replay Algorithm 1 and get the logged solutions."""
    png, qp = tmp_path / "s.png", tmp_path / "qp.npz"
    _run(["step", "--amplitude", "6um", "--duration", "4ms", "--plot", str(png), "--save-qp", str(qp)])
    assert png.read_bytes()[:4] == b"\x89PNG"
    d = np.load(qp)
    H, Phi, du, J = d["H"], d["Phi"], float(d["du_max"]), int(d["J_max"])
    assert H.shape == (8, 8) and Phi.shape == (8, 50) and J == 20
    assert d["xi_e"].shape == (100, 50) and d["U"].shape == (100, 8)
    w = np.linalg.eigvalsh(H)
    L, mu = w[-1], w[0]
    beta = (np.sqrt(L) - np.sqrt(mu)) / (np.sqrt(L) + np.sqrt(mu))
    for k in (0, 10, 50, 99):
        f = Phi @ d["xi_e"][k] / L                       # Algorithm 1, line 1
        U = d["U0"][k].copy()
        v = U.copy()
        for _ in range(J):
            t = v - H @ v / L - f                        # line 3
            U_new = np.clip(t, -du, du)                  # line 4
            v = (1 + beta) * U_new - beta * U            # line 5
            U = U_new
        np.testing.assert_allclose(U, d["U"][k], rtol=0, atol=1e-12)


def test_step_bad_input():
    r = CliRunner().invoke(main, ["step", "--amplitude", "5parsec"])
    assert r.exit_code == 2 and "parsec" in r.output
    r = CliRunner().invoke(main, ["step", "--amplitude", "80um"])
    assert r.exit_code == 2 and "travel" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(main, ["step", "--gamma", "0"])
    assert r.exit_code == 2 and "gamma" in r.output


def test_bench_control_small():
    r = _run(["bench", "control", "--blocks", "3", "--block", "200", "--cvxpy-qps", "5", "--json"])
    d = json.loads(r.output[r.output.index("{"):])
    assert d["closed_loop"]["mpc"]["median_us"] > 0 and d["closed_loop"]["linear"]["median_us"] > 0
    s8, sr = d["qp_sets"]["step_8um"], d["qp_sets"]["random_steps"]
    assert s8["n_qp"] == 750 and s8["n_active"] == 0 and sr["n_active"] > 0
    for s in (s8, sr):
        a = s["accuracy"]
        assert 0 < a["error"]["p50"] <= a["error"]["p99"] <= a["error"]["max"] <= 1e-2
        assert a["cost_gap"]["p99"] <= 1e-3 and s["accuracy_targets_met"]
        assert s["fgm_replay_vs_loop_max_abs"] < 1e-12     # the timed FGM is the loop's own
        assert s["fgm_us"] > 0 and s["daqp"]["python_call_us"] > 0 and s["daqp"]["mimo_solve_us"] > 0
    assert sr["accuracy"]["error_active"]["max"] <= 1e-2
    assert d["other_solvers_random_steps"]["osqp_max_error"] < 1e-5
    assert set(d["targets"]) >= {"closed_loop_sample_le_1us", "step_8um_p99_error_le_1e-2"}


def test_the_time_budget_counts_the_tuning_and_the_exact_twin():
    """A long step at paper-contrast (J = 1715: about 200 us a sample) is refused before it runs,
    where the default's cheap FGM loop alone would fit; the exact-QP twin of a single step
    (about 0.2 ms a sample in Python) is counted too."""
    from afmscan.sim.sim_budget import seconds_per_sample
    from afmscan.control import MPCConfig

    assert seconds_per_sample(MPCConfig.named("paper-contrast")) > 20 * seconds_per_sample(MPCConfig())
    r = CliRunner().invoke(main, ["--max-time", "30s", "step", "--tuning", "paper-contrast", "--duration", "4s",
                                  "--sweep", "1um"])
    assert r.exit_code == 2 and "time budget" in r.output, r.output
    r = CliRunner().invoke(main, ["--max-time", "30s", "step", "--duration", "10s"])
    assert r.exit_code == 2 and "time budget" in r.output, r.output
