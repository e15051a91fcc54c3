"""The fixed-point FGM against the float FGM, the bounds, the preconditioner, the fgm-study (the formats:
tests/control/test_fixed_point.py; the hardware budget: tests/export/test_hardware_budget.py)."""

import json

import numpy as np
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.control import design_controller
from afmscan.studies.fgm_bounds import (certified_contraction, certified_iterations, fgm_rate, precondition,
                                        richter_error_bound)
from afmscan.studies.fgm_accuracy import fgm_accuracy, fgm_float_history
from afmscan.control.fixed_point import fgm_fixed


def test_fixed_point_converges_to_float_as_word_size_grows(fgm_setup, fixed_design):
    ctrl, qps = fgm_setup
    xi = qps["xi_e"][qps["index"]]
    q = xi @ qps["Phi"].T
    du = qps["du_max"]
    J = 60
    fl = fgm_float_history(qps["H"], q, qps["U0"], -du, du, J, qps["L"], qps["mu"])
    errs = []
    for W in (12, 16, 20, 24, 28, 32):
        fp = fixed_design(qps, ctrl, W)
        h = fgm_fixed(fp, fp.quantize_state(xi), fp.quantize_iterate(qps["U0"]), J)
        errs.append(np.max(np.abs(fp.to_volts(h) - fl)))
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 1e-6 * du and errs[0] > 1e3 * errs[-1]


def test_richter_bound_is_above_the_measured_error(fgm_setup):
    _, qps = fgm_setup
    H, du = qps["H"], qps["du_max"]
    xi = qps["xi_e"][qps["index"]]
    q = xi @ qps["Phi"].T
    rng = np.random.default_rng(1)
    starts = {"warm": qps["U0"], "cold": np.zeros_like(qps["U0"]),
              "random": rng.uniform(-du, du, qps["U0"].shape)}
    for U0 in starts.values():
        J = 80
        h = fgm_float_history(H, q, U0, -du, du, J, qps["L"], qps["mu"])
        err = np.linalg.norm(h - qps["U_star"][:, None, :], axis=2)
        bound = richter_error_bound(H, q, U0, qps["U_star"], J, qps["L"], qps["mu"])
        assert np.all(bound >= err * (1 - 1e-9) - 1e-12)
    # the data-free certificate: ||U_J - U*|| <= c(kappa, J) ||U_0 - U*||, any start
    kappa = qps["L"] / qps["mu"]
    for J in (5, 20, 60):
        c = certified_contraction(kappa, J)
        h = fgm_float_history(H, q, starts["random"], -du, du, J, qps["L"], qps["mu"])
        e0 = np.linalg.norm(starts["random"] - qps["U_star"], axis=1)
        eJ = np.linalg.norm(h[:, -1] - qps["U_star"], axis=1)
        assert np.all(eJ <= c * e0 + 1e-12)


def test_certified_iterations_inverts_the_certificate():
    for kappa in (3.0, 30.0, 300.0):
        J = certified_iterations(kappa, 1e-3)
        assert certified_contraction(kappa, J) <= 1e-3 < certified_contraction(kappa, J - 1)
    assert certified_iterations(30.0, 1e-3) < certified_iterations(300.0, 1e-3)
    assert np.all(np.diff(fgm_rate(100.0, np.arange(50))) < 0)


def test_preconditioner_lowers_kappa(stage_model, fgm_setup):
    rng = np.random.default_rng(0)
    A = rng.standard_normal((10, 10))
    H0 = A @ A.T + 10 * np.eye(10)
    D0 = np.logspace(0, 3, 10)
    H = H0 * np.outer(D0, D0)                    # badly scaled variables
    for m in ("jacobi", "ruiz", "sdp"):
        p = precondition(H, m)
        assert p.kappa_after < p.kappa_before / 100
        np.testing.assert_allclose(p.H, H * np.outer(p.D, p.D))
    p = precondition(H, "sdp")
    assert p.kappa_after <= precondition(H, "jacobi").kappa_after * (1 + 1e-6)
    # on the stage's MIMO Hessian the optimal diagonal never raises kappa
    ctrl, qps = fgm_setup
    p = precondition(qps["H"], "sdp")
    assert p.kappa_after <= p.kappa_before * (1 + 1e-9)
    _, ub = p.transform(qps["Phi"], qps["du_max"])
    # the scaled QP (W = U / D, bounds du_max / D) has the same solution
    q = qps["xi_e"][qps["index"][3]] @ qps["Phi"].T
    hist = fgm_float_history(p.H, (p.D * q)[None], np.zeros((1, len(q))), -ub, ub, 3000)
    np.testing.assert_allclose(hist[0, -1] * p.D, qps["U_star"][3], atol=1e-8)


def test_fgm_accuracy_reports_bits_and_bounds(fgm_setup):
    ctrl, qps = fgm_setup
    r = fgm_accuracy(qps, (12, 24, 32), J=30, controller=ctrl, J_check=20)
    assert r["bits_needed"] in (24, 32)
    assert not r["at_J_check"]["ok"]["12"]
    assert all(b >= f for b, f in zip(r["richter_bound"]["max"], r["float"]["max"]))
    assert len(r["fixed"]["24"]["max"]) == 31


def test_cli_fgm_study_json(tmp_path):
    plot = tmp_path / "fig4.png"
    r = CliRunner().invoke(main, ["fgm-study", "--weighting", "output", "--word-sizes", "16,32", "--iterations", "25",
                                  "--states", "4",
                                  "--weights", "1", "--horizon", "6", "--window", "3ms", "--plot", str(plot),
                                  "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    p = d["panels"][0]
    for key in ("kappa", "float", "fixed", "richter_bound", "bits_needed", "at_J_check", "iterations"):
        assert key in p
    assert set(p["fixed"]) == {"16", "32"} and len(p["float"]["max"]) == 26
    assert d["hardware"]["32"]["dsp_slices"] == 12 * 4 and plot.is_file()
    bad = CliRunner().invoke(main, ["fgm-study", "--word-sizes", "40"])
    assert bad.exit_code == 2


def test_bits_needed_at_the_default_tuning_is_exact(stage_model):
    """The default tuning's fixed-point FGM needs exactly 20 bits (5 um step) and 21 (8 um: a
    larger state range, one bit less of resolution) for 1e-3 du_max at J = 40, over any seed.

    Judged at J = 40, where float Algorithm 1 itself meets the tolerance: at J = 20 float's
    error (1.2e-3 V on the worst QP) is above it, and the criterion degenerates to "within
    10 % of float", whose threshold word size flips with the sampled QPs (20-22 bits)."""
    from afmscan.control import MPCConfig
    from afmscan.stage.truth import truth_plant
    from afmscan.studies.fgm_accuracy import fgm_accuracy, trajectory_qps

    ctrl = design_controller(stage_model, MPCConfig())
    truth = truth_plant(stage_model)
    for amp, bits in ((5e-6, 20), (8e-6, 21)):
        for seed in (0, 3):
            qps = trajectory_qps(ctrl, truth, amp, 0.03, seed, n_states=25, window_s=0.01)
            r = fgm_accuracy(qps, (18, 19, 20, 21, 22, 24, 32), J=40, controller=ctrl, J_check=40)
            assert r["float_meets_tolerance"]
            assert r["bits_needed"] == bits, (amp, seed, r["at_J_check"])
            # the formula's margin: the criterion (worst error / limit <= 1) is decided by >= 5 %
            # on both sides of the threshold, so a last-bit change of the QPs (one LSB of the
            # quantised inputs, far below 5 % of the error) cannot flip the count
            worst = r["at_J_check"]["worst_ratio_to_limit"]
            assert worst[str(bits)] <= 0.95 and worst[str(bits - 1)] >= 1.05, worst
    r20 = fgm_accuracy(qps, (24, 32), J=20, controller=ctrl, J_check=20)
    assert not r20["float_meets_tolerance"]
