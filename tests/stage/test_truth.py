import numpy as np
import pytest

from afmscan.stage.truth import TruthConfig, apply_amplifier, simulate_open_loop, truth_plant


def test_truth_differs_from_model_but_same_dc_gain(stage_model):
    truth = truth_plant(stage_model)
    assert truth.linear.n_states > stage_model.n_states            # unmodelled modes and creep
    gm, gt = stage_model.dc_gains(), truth.linear.dc_gains()
    for ax in ("x", "y"):
        assert gt[ax] == pytest.approx(gm[ax], rel=0.05)
        assert gt[ax] != pytest.approx(gm[ax], rel=1e-4)
    f = np.array([2000.0, 2600.0, 3000.0])
    Gm = stage_model.axis("x").frequency_response(f)
    Gt = truth.linear.axis("x").frequency_response(f)
    assert np.max(np.abs(Gt - Gm) / np.abs(Gm)) > 0.2             # the 2.6 kHz mode shows


def test_truth_is_stable(stage_model):
    truth = truth_plant(stage_model)
    assert np.max(np.abs(np.linalg.eigvals(truth.linear.A))) < 1


def test_open_loop_step_reaches_dc_gain_and_creeps(stage_model):
    cfg = TruthConfig(sensor_noise_m_rms=0.0, drift_rate_m_per_s=0.0, drift_random_walk_m_per_sqrt_s=0.0)
    truth = truth_plant(stage_model, cfg)
    n = 25000   # 1 s
    u = np.full((n, 2), 1.0)
    y, u_app = simulate_open_loop(truth, u, disturb=False)
    # the amplifier slews: 0.198 V per sample, so 1 V takes 6 samples
    assert u_app[0, 0] == pytest.approx(0.198)
    assert u_app[5, 0] == pytest.approx(1.0)
    g = truth.linear.dc_gains()
    np.testing.assert_allclose(y[-1], [g["x"], g["y"]], rtol=2e-3)
    # creep: still rising between 20 ms and 1 s
    assert np.all(y[-1] - y[500] > 0.005)


def test_amplifier_limits():
    u = apply_amplifier(np.array([12.0, -0.05]), np.array([9.9, 0.0]), 0.198, 10.0)
    np.testing.assert_allclose(u, [10.0, -0.05])


def test_seeded_reproducibility(stage_model):
    truth = truth_plant(stage_model)
    u = np.zeros((2000, 2))
    y1, _ = simulate_open_loop(truth, u, seed=7)
    y2, _ = simulate_open_loop(truth, u, seed=7)
    y3, _ = simulate_open_loop(truth, u, seed=8)
    np.testing.assert_array_equal(y1, y2)
    assert not np.array_equal(y1, y3)
    noise_m = np.std(np.diff(y1[:, 0])) / np.sqrt(2) * stage_model.sensor_m_per_V
    assert noise_m == pytest.approx(1e-9, rel=0.15)


def test_bad_config_rejected():
    with pytest.raises(ValueError, match="du_max_V"):
        TruthConfig(du_max_V=0)


def test_resonance_shift_moves_poles_and_zeros_together(stage_model):
    """A resonance shift stretches the axis' response in frequency: poles and zeros both move
    by about 1 + shift, the DC gain stays."""
    from afmscan.control.inverse_optimal import invariant_zeros

    def freqs(cfg):
        a = truth_plant(stage_model, cfg).linear.axis("x")
        p = np.linalg.eigvals(a.A)
        z = invariant_zeros(a.A, a.B, a.C)
        z = z[np.abs(z) > 0.5]                            # the zeros of the dynamics, not of the sampling
        hz = lambda r: np.sort(np.abs(np.log(r.astype(complex)) / a.Ts_s) / (2 * np.pi))  # noqa: E731
        return hz(p), hz(z), truth_plant(stage_model, cfg).linear.dc_gains()["x"]

    base = dict(hf_modes=(), creep_fraction=0.0)
    p0, z0, g0 = freqs(TruthConfig(**base))
    p1, z1, g1 = freqs(TruthConfig(resonance_shift=0.1, **base))
    np.testing.assert_allclose(p1, 1.1 * p0, rtol=1e-9)
    lo = z0 < 2000.0                                      # the zeros of the modelled band
    np.testing.assert_allclose(z1[:lo.sum()], 1.1 * z0[lo], rtol=1e-4)
    assert g1 == pytest.approx(g0, rel=1e-9)
