import numpy as np
import pytest

from afmscan.control import MPCConfig, design_controller
from afmscan.control.reference_solvers import solve_daqp
from afmscan.sim.closed_loop import simulate
from afmscan.sim.settling import is_stable, settle_time_absolute, settle_time_relative


def _step(n, amp_m, axes=(0, 1)):
    r = np.zeros((n, 2))
    r[:, list(axes)] = amp_m
    return r


def test_small_steps_constraints_inactive_and_controllers_agree(setup, stage_model):
    """The paper's Fig. 5: with constraints inactive the MPC is the linear law of eq. (7)."""
    ctrl, truth = setup
    amp = 0.2e-6
    r = _step(1500, amp)
    lin = simulate(ctrl, truth, r, kind="linear", seed=1)
    mpc = simulate(ctrl, truth, r, kind="mpc", seed=1)
    exact = simulate(design_controller(stage_model, MPCConfig(J_max=2000)), truth, r, kind="mpc", seed=1)
    assert not mpc.active.any() and not lin.active.any() and not exact.active.any()
    assert np.max(np.abs(exact.y_m - lin.y_m)) < 1e-12      # the same law, solved exactly
    assert np.max(np.abs(mpc.y_m - lin.y_m)) < 0.05 * amp   # J_max = 20: the FGM's own error
    for a in range(2):
        t_l = settle_time_absolute(lin.t_s, lin.y_m[:, a], amp, 20e-9)
        t_m = settle_time_absolute(mpc.t_s, mpc.y_m[:, a], amp, 20e-9)
        assert abs(t_l - t_m) <= 2e-4


def test_large_step_mpc_settles_linear_fails(setup):
    """The paper's Figs. 6-7: an 8 um step destabilises the saturated linear law, not the MPC."""
    ctrl, truth = setup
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


def test_zero_offset_despite_model_mismatch(setup):
    """The disturbance estimator removes the offset that gain error and creep would leave."""
    ctrl, truth = setup
    amp = 5e-6
    res = simulate(ctrl, truth, _step(5000, amp), kind="mpc", seed=2)
    tail = res.y_m[-1000:]
    assert np.all(np.abs(tail.mean(axis=0) - amp) < 3e-9)
    ts = [settle_time_absolute(res.t_s, res.y_m[:, a], amp, 20e-9, 20) for a in range(2)]
    assert all(t is not None and t < 0.015 for t in ts)


def test_fgm_20_closed_loop_close_to_exact(setup, stage_model):
    """J_max = 20 warm-started FGM tracks like a (near) exact solve of every QP."""
    ctrl, truth = setup
    exact = design_controller(stage_model, MPCConfig(J_max=1000))
    r = _step(500, 8e-6)
    a = simulate(ctrl, truth, r, seed=5, log_qp=True)
    b = simulate(exact, truth, r, seed=5)
    assert np.max(np.abs(a.y_m - b.y_m)) < 0.02 * 8e-6
    # once the step transient is over, each logged QP solution is near the exact one for
    # its own state (during the first moves, kappa = 5 900 leaves 20 iterations short)
    ax = ctrl.axes[0]
    errs = [np.linalg.norm(a.qp["U"][k, 0] - solve_daqp(ax.H, ax.Phi @ a.qp["xi"][k, 0, :ax.n_states], ax.du_max_V))
            for k in range(250, 500, 25)]
    assert max(errs) < 0.01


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


def test_thresholds_bracket_the_contrast(setup):
    from afmscan.studies.thresholds import step_sweep

    ctrl, truth = setup
    out = step_sweep(ctrl, truth, [0.25e-6, 5e-6, 8e-6], duration_s=0.04)
    lo, hi = out["inactive_threshold_m"], out["linear_fails_from_m"]
    assert 0.5e-6 < lo < 3e-6
    assert hi is not None and lo < hi <= 8e-6
    first = out["rows"][0]
    assert first["mpc"]["constraint_active_fraction"] == 0 and first["linear"]["constraint_active_fraction"] == 0
    assert first["mpc"]["relative_band_below_noise"]
