"""The closed-loop kernel (numba) against its numpy twin, sample for sample."""

import numpy as np
import pytest

from afmscan.sim.closed_loop import simulate


def _step(n, amp_m, axes=(0, 1)):
    r = np.zeros((n, 2))
    r[:, list(axes)] = amp_m
    return r


@pytest.mark.parametrize("kind", ["mpc", "linear"])
def test_numba_kernel_matches_numpy_twin(setup, kind):
    ctrl, truth = setup
    r = _step(300, 12e-6)
    a = simulate(ctrl, truth, r, kind=kind, seed=3, backend="numba", log_qp=True)
    b = simulate(ctrl, truth, r, kind=kind, seed=3, backend="numpy", log_qp=True)
    scale = np.max(np.abs(b.y_V))
    np.testing.assert_allclose(a.y_V, b.y_V, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(a.u_V, b.u_V, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    np.testing.assert_allclose(a.qp["xi"], b.qp["xi"], rtol=0, atol=1e-9)
    if kind == "mpc":
        np.testing.assert_allclose(a.qp["U"], b.qp["U"], rtol=0, atol=1e-9)
        assert a.active.any()


def test_settling_stop_matches_twin(setup):
    """A settling move stops after the hold, at the same sample in both backends."""
    from afmscan.sim.closed_loop import run_arrays
    from afmscan.sim.packing import initial_state, pack_loop

    ctrl, truth = setup
    arrays = pack_loop(ctrl, truth, "mpc")
    r = np.full((1000, 2), 1.0)     # 5 um on both axes, in sensor volts
    rng = np.random.default_rng(0)
    drift, noise = np.zeros((1000, 2)), rng.standard_normal((1000, 2)) * 2e-4
    bound = np.full(2, 20e-9 / ctrl.model.sensor_m_per_V)
    out = [run_arrays(arrays, initial_state(arrays), r, drift, noise, backend=b, stop_bound_V=bound,
                      stop_hold=20) for b in ("numba", "numpy")]
    assert out[0]["n_done"] == out[1]["n_done"] < 1000
    y = out[0]["y"]
    assert np.all(np.abs(y[-20:] - 1.0) <= bound[0]) and len(y) == out[0]["n_done"]


def test_dense_fallback_of_the_kernel_matches_the_modal_path(setup):
    """A model with nearly repeated poles runs its truth plant and estimator dense in the
    kernel (block_diagonal_form's fallback): the same loop as the modal path."""
    from dataclasses import replace

    from afmscan.sim.closed_loop import run_arrays
    from afmscan.sim.packing import initial_state, pack_loop

    ctrl, truth = setup
    arrays = pack_loop(ctrl, truth, "mpc")
    dense = replace(arrays, em_pairs=np.full_like(arrays.em_pairs, -1), tm_pairs=np.full_like(arrays.tm_pairs, -1))
    r = np.zeros((400, 2))
    r[:, :] = 2.0                                        # 10 um on both axes, sensor volts
    rng = np.random.default_rng(1)
    drift, noise = rng.standard_normal((400, 2)) * 1e-4, rng.standard_normal((400, 2)) * 2e-4
    a = run_arrays(arrays, initial_state(arrays), r, drift, noise)
    b = run_arrays(dense, initial_state(dense), r, drift, noise)
    np.testing.assert_allclose(a["y"], b["y"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a["u"], b["u"], rtol=0, atol=1e-12)


def test_kernel_matches_twin_on_other_truth_plants_and_tunings(stage_model):
    """Faults (resonance shift, extra delay) and a horizon without an unrolled FGM."""
    from afmscan.control import MPCConfig, design_controller
    from afmscan.stage.truth import TruthConfig, truth_plant

    for cfg, tc in ((MPCConfig(horizon=7, J_max=15), TruthConfig(resonance_shift=0.1, extra_delay_samples=3)),
                    (MPCConfig(horizon=6, gamma=300.0), TruthConfig(gain_error=-0.2)),
                    (MPCConfig(weighting="output", gamma=0.3, fgm_tol_V=1e-6), TruthConfig())):
        ctrl = design_controller(stage_model, cfg)
        truth = truth_plant(stage_model, tc)
        r = _step(200, 15e-6)
        a = simulate(ctrl, truth, r, seed=4, backend="numba", log_qp=True)
        b = simulate(ctrl, truth, r, seed=4, backend="numpy", log_qp=True)
        np.testing.assert_allclose(a.y_V, b.y_V, rtol=0, atol=1e-9 * np.max(np.abs(b.y_V)))
        np.testing.assert_allclose(a.qp["U"], b.qp["U"], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(a.iterations, b.iterations)


def _moving(n, Ts):
    """A ramp on x (1 mm/s from sample 50) and a 1 um sine on y: every increment non-zero."""
    k = np.arange(n)
    r = np.zeros((n, 2))
    r[:, 0] = np.clip(k - 50, 0, None) * 1e-3 * Ts
    r[:, 1] = 1e-6 * np.sin(2 * np.pi * k / 300)
    return r


@pytest.mark.parametrize("kind", ["mpc", "linear"])
def test_preview_kernel_matches_numpy_twin(setup, kind):
    """With the reference's increments in the linear term (-Psi delta / + K_delta delta)."""
    ctrl, truth = setup
    r = _moving(400, ctrl.model.Ts_s)
    a = simulate(ctrl, truth, r, kind=kind, seed=3, backend="numba", log_qp=True, preview=True)
    b = simulate(ctrl, truth, r, kind=kind, seed=3, backend="numpy", log_qp=True, preview=True)
    np.testing.assert_allclose(a.y_V, b.y_V, rtol=0, atol=1e-9 * np.max(np.abs(b.y_V)))
    np.testing.assert_allclose(a.u_V, b.u_V, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.qp["U"], b.qp["U"], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(a.qp["delta"], b.qp["delta"])
    # the preview changed the loop (it is not a no-op on a moving reference)
    c = simulate(ctrl, truth, r, kind=kind, seed=3, backend="numba")
    assert np.max(np.abs(a.u_V - c.u_V)) > 1e-3


def test_preview_kernel_matches_twin_without_the_unrolled_fgm(stage_model, truth_setup):
    """N = 7 runs the generic FGM loop: the preview term is added there too."""
    from afmscan.control import MPCConfig, design_controller

    ctrl = design_controller(stage_model, MPCConfig(horizon=7, J_max=15))
    r = _moving(250, ctrl.model.Ts_s)
    a = simulate(ctrl, truth_setup, r, seed=4, backend="numba", log_qp=True, preview=True)
    b = simulate(ctrl, truth_setup, r, seed=4, backend="numpy", log_qp=True, preview=True)
    np.testing.assert_allclose(a.y_V, b.y_V, rtol=0, atol=1e-9 * np.max(np.abs(b.y_V)))
    np.testing.assert_allclose(a.qp["U"], b.qp["U"], rtol=0, atol=1e-9)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("kind", ["mpc", "linear"])
def test_zero_increments_reproduce_the_loop_without_preview_exactly(setup, kind, backend):
    """Constant setpoints (a step, then holds): the preview path is bit for bit the plain loop."""
    ctrl, truth = setup
    r = _step(300, 12e-6)                # a held step: every increment is zero
    a = simulate(ctrl, truth, r, kind=kind, seed=5, backend=backend, preview=True)
    b = simulate(ctrl, truth, r, kind=kind, seed=5, backend=backend, preview=False)
    for f in ("y_V", "u_V", "du_V", "dhat_V", "active", "iterations"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_preview_qp_log_gives_the_qps_the_fgm_solved(setup):
    """The logged -Psi delta completes the linear term: against exact solutions of those QPs the
    FGM's are as accurate as without preview (a wrong term would show as a large error)."""
    from afmscan.sim.qp_accuracy import qp_accuracy

    ctrl, truth = setup
    r = _moving(400, ctrl.model.Ts_s)
    res = simulate(ctrl, truth, r, seed=2, log_qp=True, preview=True)
    acc, arr = qp_accuracy(ctrl, res)
    assert np.abs(arr["q_preview"]).max() > 1e-3 * np.abs(arr["q"]).max()
    # as accurate as the same run's QPs without preview (measured: p99 4.06e-5 against 4.07e-5)
    plain, _ = qp_accuracy(ctrl, simulate(ctrl, truth, r, seed=2, log_qp=True))
    assert acc["error"]["p99"] <= 1e-4
    assert acc["error"]["p99"] <= 1.5 * plain["error"]["p99"]
    # dropping the preview term makes the logged QPs disagree with what the FGM solved
    res.qp.pop("delta")
    wrong, _ = qp_accuracy(ctrl, res)
    assert wrong["error"]["max"] > 10 * acc["error"]["max"]


def test_r_ahead_checks(setup):
    from afmscan._shared.errors import InputError
    from afmscan.sim.closed_loop import run_arrays
    from afmscan.sim.packing import initial_state, pack_loop

    ctrl, truth = setup
    arrays = pack_loop(ctrl, truth, "mpc")
    z = np.zeros((10, 2))
    with pytest.raises(InputError, match=r"r_ahead_V must have shape \(4, 2\)"):
        run_arrays(arrays, initial_state(arrays), z, z, z, preview=True, r_ahead_V=np.zeros((3, 2)))
    with pytest.raises(InputError, match="only read with preview=True"):
        run_arrays(arrays, initial_state(arrays), z, z, z, r_ahead_V=np.zeros((4, 2)))
