import json

import numpy as np
from click.testing import CliRunner

from afmscan.cli import main


def _run(args):
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    return r


def test_step_json_keys_and_contrast():
    mpc = json.loads(_run(["step", "--amplitude", "8um", "--controller", "mpc", "--json"]).output)
    lin = json.loads(_run(["step", "--amplitude", "8um", "--controller", "linear", "--json"]).output)
    for d in (mpc, lin):
        for key in ("settle_time_s", "stable", "kappa", "constraint_active_fraction", "peak_du_V"):
            assert key in d
        assert set(d["settle_time_s"]) == {"x", "y"}
    assert mpc["stable"] and not lin["stable"]
    assert all(0 < t < 6e-3 for t in mpc["settle_time_s"].values())      # the paper: 4.7-5.1 ms
    assert lin["settle_time_s"] == {"x": None, "y": None}
    assert max(mpc["peak_du_V"].values()) <= 0.198 + 1e-12
    assert 0 < mpc["constraint_active_fraction"] < 0.5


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
    assert H.shape == (24, 24) and Phi.shape == (24, 50) and J == 20
    assert d["xi_e"].shape == (100, 50) and d["U"].shape == (100, 24)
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
    for key in ("closed_loop_sample_us", "fgm_solve_us", "daqp_solve_us", "osqp_solve_us",
                "fgm_error_vs_exact"):
        assert d[key] > 0
    assert d["fgm_replay_vs_loop_max_abs"] < 1e-12
    assert d["fgm_blocks_vs_mimo_max_abs"] < 1e-12
    assert d["osqp_error_vs_exact"] < 1e-5
