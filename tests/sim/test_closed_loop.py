from dataclasses import replace

import numpy as np
import pytest

from afmscan.control import MPCConfig, design_controller
from afmscan.sim.closed_loop import simulate
from afmscan.sim.settling import is_stable, settle_time_absolute, settle_time_relative


def _step(n, amp_m, axes=(0, 1)):
    r = np.zeros((n, 2))
    r[:, list(axes)] = amp_m
    return r


def test_small_steps_constraints_inactive_and_controllers_agree(setup, stage_model):
    """The paper's Fig. 5: with constraints inactive the MPC is the linear law of eq. (7); at
    the default tuning the FGM's J_max = 20 iterations reproduce it (they converge)."""
    ctrl, truth = setup
    amp = 0.2e-6
    r = _step(1500, amp)
    lin = simulate(ctrl, truth, r, kind="linear", seed=1)
    mpc = simulate(ctrl, truth, r, kind="mpc", seed=1)
    exact = simulate(design_controller(stage_model, replace(ctrl.config, J_max=2000)), truth, r, kind="mpc", seed=1)
    assert not mpc.active.any() and not lin.active.any() and not exact.active.any()
    assert np.max(np.abs(exact.y_m - lin.y_m)) < 1e-12      # the same law, solved exactly
    assert np.max(np.abs(mpc.y_m - lin.y_m)) < 1e-3 * amp   # J_max = 20: the FGM's own error
    for a in range(2):
        t_l = settle_time_absolute(lin.t_s, lin.y_m[:, a], amp, 20e-9)
        t_m = settle_time_absolute(mpc.t_s, mpc.y_m[:, a], amp, 20e-9)
        assert abs(t_l - t_m) <= 1e-9


def test_large_step_mpc_settles_linear_fails(stage_model, truth_setup):
    """The paper's Figs. 6-7, at the tuning that shows them ("paper-contrast"): an 8 um step
    destabilises the saturated linear law, not the MPC."""
    truth = truth_setup
    ctrl = design_controller(stage_model, MPCConfig.named("paper-contrast"))
    amp = 8e-6
    r = _step(2500, amp)
    mpc = simulate(ctrl, truth, r, kind="mpc", seed=1)
    lin = simulate(ctrl, truth, r, kind="linear", seed=1)
    for a in range(2):
        ts = settle_time_relative(mpc.t_s, mpc.y_m[:, a], amp, 0.0)
        assert ts is not None and ts < 6e-3          # the paper: 4.7-5.1 ms
        assert is_stable(mpc.y_m[:, a], amp, 0.0)
        assert not is_stable(lin.y_m[:, a], amp, 0.0)
    assert np.all(np.abs(mpc.du_V) <= ctrl.model.du_max_V * (1 + 1e-12))
    assert mpc.active.any()


def test_default_settles_fast_and_its_linear_law_too(setup):
    """At the default tuning the 8 um step settles within 1 % in 3.64 / 4.56 ms, the MPC equals
    the linear law (constraints inactive below 8.57 um), and the saturated linear law does not
    fail: the contrast needs the named tuning (docs/control.md)."""
    ctrl, truth = setup
    amp = 8e-6
    r = _step(1000, amp)
    mpc = simulate(ctrl, truth, r, kind="mpc", seed=0)
    lin = simulate(ctrl, truth, r, kind="linear", seed=0)
    assert not mpc.active.any()
    for a, limit in ((0, 3.7e-3), (1, 4.6e-3)):
        for res in (mpc, lin):
            ts = settle_time_relative(res.t_s, res.y_m[:, a], amp, 0.0)
            assert ts is not None and ts <= limit and is_stable(res.y_true_m[:, a], amp, 0.0)
    assert np.max(np.abs(mpc.y_m - lin.y_m)) < 1e-3 * amp


def test_zero_offset_despite_model_mismatch(setup):
    """The disturbance estimator removes the offset that gain error and creep would leave."""
    ctrl, truth = setup
    amp = 5e-6
    res = simulate(ctrl, truth, _step(5000, amp), kind="mpc", seed=2)
    tail = res.y_m[-1000:]
    assert np.all(np.abs(tail.mean(axis=0) - amp) < 3e-9)
    ts = [settle_time_absolute(res.t_s, res.y_m[:, a], amp, 20e-9, 20) for a in range(2)]
    assert all(t is not None and t < 0.015 for t in ts)


@pytest.mark.parametrize("amp, duration", [(8e-6, 0.03), (30e-6, 0.06)])
def test_fgm_20_closed_loop_solves_every_qp_from_the_step_on(setup, amp, duration):
    """J_max = 20 warm-started FGM against the exact QP on every sample from k = 0: each QP's
    solution error ||U - U*|| / max(||U*||, du_max) and cost gap (sim.qp_accuracy), and the
    trajectory against the closed loop that solves every QP exactly (DAQP). The 8 um step is
    the issue's target set (no bound active at this tuning); the 30 um step has active bounds."""
    from afmscan.sim.qp_accuracy import qp_accuracy
    from afmscan.sim.qp_accuracy import simulate_exact

    ctrl, truth = setup
    r = _step(int(round(duration / ctrl.model.Ts_s)), amp)
    a = simulate(ctrl, truth, r, seed=5, log_qp=True)
    s, arr = qp_accuracy(ctrl, a)
    assert s["n_qp"] == len(r)
    assert s["error"]["max"] <= 1e-2 and s["cost_gap"]["max"] <= 1e-3
    first = arr["metrics"]["error"][:25]                 # the first moves of the step
    assert np.all(first <= 1e-2)
    if amp > 20e-6:
        assert s["n_active"] > 0 and s["error_active"]["max"] <= 1e-2
    b = simulate_exact(ctrl, truth, r, seed=5)
    assert np.max(np.abs(a.y_true_m - b.y_true_m)) < 1e-3 * amp


def test_seeded_runs_are_repeatable(setup):
    ctrl, truth = setup
    r = _step(400, 3e-6)
    a = simulate(ctrl, truth, r, seed=9)
    b = simulate(ctrl, truth, r, seed=9)
    c = simulate(ctrl, truth, r, seed=10)
    np.testing.assert_array_equal(a.y_V, b.y_V)
    assert not np.array_equal(a.y_V, c.y_V)


def test_bad_setpoints(setup):
    ctrl, truth = setup
    with pytest.raises(ValueError, match="shape"):
        simulate(ctrl, truth, np.zeros((10, 3)))
    with pytest.raises(ValueError, match="finite"):
        simulate(ctrl, truth, np.full((10, 2), np.nan))


def test_thresholds_bracket_the_contrast(stage_model, truth_setup):
    """At "paper-contrast" (N 12, R = 30 I): constraints inactive below 1.56 um, the saturated
    linear law settles 7 um and fails at the paper's 7.465 um step, which the MPC settles."""
    from afmscan.studies.thresholds import step_sweep

    ctrl = design_controller(stage_model, MPCConfig.named("paper-contrast"))
    out = step_sweep(ctrl, truth_setup, [0.25e-6, 7e-6, 7.465e-6], duration_s=0.04)
    lo, hi = out["inactive_threshold_m"], out["linear_fails_from_m"]
    assert 1.5e-6 < lo < 1.6e-6
    assert hi == 7.465e-6
    assert out["rows"][1]["linear"]["stable"]
    first = out["rows"][0]
    assert first["mpc"]["constraint_active_fraction"] == 0 and first["linear"]["constraint_active_fraction"] == 0
    assert first["mpc"]["relative_band_below_noise"]


def test_no_contrast_in_range_at_the_default(setup):
    """The honest finding of docs/control.md: at the converged default the saturated linear law
    settles every step the stage can make in its y range up to 30 um."""
    from afmscan.studies.thresholds import step_sweep

    ctrl, truth = setup
    out = step_sweep(ctrl, truth, [10e-6, 30e-6], duration_s=0.06)
    assert 8.5e-6 < out["inactive_threshold_m"] < 8.7e-6
    assert out["linear_fails_from_m"] is None
    for row in out["rows"]:
        assert row["linear"]["stable"] and row["mpc"]["stable"]
