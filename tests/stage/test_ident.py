"""System identification (issue #7): swept sine, FRF -> impulse response, ERA, refinement."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from afmscan.stage import npxy100a
from afmscan.stage.axis import axis_from_zpk, axis_modes
from afmscan.stage.frf_io import (MeasuredFRF, load_frf, relative_error_stats, save_frf_csv,
                                  save_frf_json)
from afmscan.stage.ident import (compare_resonances, era, identify_axis, identify_simulated,
                                 impulse_from_frf, remove_delay, stabilize, suggest_order,
                                 with_axis)
from afmscan.stage.model import load_model, save_model
from afmscan.stage.swept_sine import (_simulate_axis, first_fourier_coefficient, swept_sine_frf,
                                      sweep_frequencies)
from afmscan.stage.truth import simulate_open_loop, truth_plant

TS = 40e-6


def _pair(f_Hz, zeta):
    wn = 2 * np.pi * f_Hz
    s = -zeta * wn + 1j * wn * np.sqrt(1 - zeta ** 2)
    return [np.exp(s * TS), np.exp(np.conj(s) * TS)]


@pytest.fixture(scope="module")
def known_axis():
    """A 5th-order axis with two resonances and 4 samples of delay (poles known exactly)."""
    poles = [np.exp(-2 * np.pi * 80 * TS)] + _pair(500, 0.05) + _pair(1800, 0.03)
    zeros = _pair(1300, 0.04)
    dc = np.real(np.prod(1 - np.array(zeros)) / np.prod(1 - np.array(poles)))
    return axis_from_zpk("x", zeros, poles, 0.8 / dc, 4, TS)


# ------------------------------------------------------------------ swept sine

@settings(max_examples=40, deadline=None)
@given(a=st.floats(0.01, 5.0), phi=st.floats(-np.pi, np.pi), p=st.integers(1, 40),
       M=st.integers(100, 3000))
def test_first_fourier_coefficient_is_exact_over_whole_periods(a, phi, p, M):
    if 2 * p >= M:
        return
    f = p / (M * TS)
    k = np.arange(M)
    x = a * np.sin(2 * np.pi * f * TS * k + phi) + 0.3   # the offset is rejected exactly
    X = first_fourier_coefficient(x, f, TS)
    assert X == pytest.approx(a * np.exp(1j * (phi - np.pi / 2)), abs=1e-9 * max(1, a))


def test_modal_simulation_matches_the_reference_simulator(stage_model):
    truth = truth_plant(stage_model)
    rng = np.random.default_rng(3)
    u = np.cumsum(rng.uniform(-0.1, 0.1, (2000, 2)), axis=0)
    y, _ = simulate_open_loop(truth, u, disturb=False)
    np.testing.assert_allclose(_simulate_axis(truth.linear.axis("y"), u[:, 1]), y[:, 1],
                               rtol=0, atol=1e-11)


def test_swept_sine_of_known_system_is_its_exact_frf(known_axis):
    freqs = sweep_frequencies(TS, 10.0, None, 40)
    r = swept_sine_frf(known_axis, freqs, amplitude_V=2.0, settle_s=0.2)
    G = known_axis.frequency_response(r.frf.freqs_Hz)
    np.testing.assert_allclose(r.frf.response, G, rtol=1e-9)
    # frequencies moved by less than 1 / (2 M) onto whole periods in whole samples
    assert np.all(np.abs(r.frf.freqs_Hz / freqs - 1) <= 0.5 / r.window_samples + 1e-12)
    np.testing.assert_allclose(r.frf.freqs_Hz * r.window_samples * TS, r.window_periods, rtol=1e-12)
    assert r.seed is None


def test_swept_sine_on_truth_respects_amplifier_and_is_seeded(stage_model):
    truth = truth_plant(stage_model)
    freqs = sweep_frequencies(TS, 10.0, None, 30)
    r1 = swept_sine_frf(truth, freqs, axis="x", seed=5)
    r2 = swept_sine_frf(truth, freqs, axis="x", seed=5)
    r3 = swept_sine_frf(truth, freqs, axis="x", seed=6)
    np.testing.assert_array_equal(r1.frf.response, r2.frf.response)
    assert not np.array_equal(r1.frf.response, r3.frf.response)
    assert r1.max_du_V <= 0.198 and r1.max_u_V <= 10.0
    assert r1.amplitude_V[0] == 1.0 and r1.amplitude_V[-1] < 0.1      # capped by the slew limit
    # below the unmodelled mode and above the noise the truth's FRF is measured well
    G = truth.linear.axis("x").frequency_response(r1.frf.freqs_Hz)
    lo = r1.frf.freqs_Hz < 1500
    assert np.median(np.abs(r1.frf.response[lo] - G[lo]) / np.abs(G[lo])) < 1e-3
    with pytest.raises(ValueError, match="amplifier saturates"):
        swept_sine_frf(truth, freqs, amplitude_V=12.0)
    with pytest.raises(ValueError, match="Nyquist"):
        swept_sine_frf(truth, [100.0, 13000.0])


# ------------------------------------------------------------------ ERA

def test_era_on_exact_impulse_response_recovers_the_poles(known_axis):
    A, B, C = known_axis.A, known_axis.B, known_axis.C
    h = np.zeros(400)
    x = B[:, 0].copy()
    for k in range(1, 400):            # h[k] = C A^(k-1) B, h[0] = D = 0
        h[k] = C[0] @ x
        x = A @ x
    r = era(h, 5)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(r.A)),
                               np.sort_complex(np.linalg.eigvals(A)), atol=1e-10)
    assert r.singular_values[5] < 1e-10 * r.singular_values[0]       # rank 5 exactly
    assert suggest_order(r.singular_values) == 5
    with pytest.raises(ValueError, match="order"):
        era(h, 0)


def test_impulse_from_frf_matches_markov_parameters(known_axis):
    N = 4096
    f = np.arange(1, N // 2 + 1) / (N * TS)
    H = known_axis.frequency_response(f, with_delay=False)
    h = impulse_from_frf(f, H, TS, N)
    A, B, C = known_axis.A, known_axis.B, known_axis.C
    x = B[:, 0].copy()
    ref = np.zeros(200)
    for k in range(1, 200):
        ref[k] = C[0] @ x
        x = A @ x
    # exact on the grid; only DC is interpolated (held from the first bin)
    assert np.max(np.abs(h[:200] - ref)) < 1e-4 * np.max(np.abs(ref))


def test_remove_delay_and_stabilize():
    f = np.array([100.0, 1000.0])
    G = np.exp(-2j * np.pi * f * TS * 7)
    np.testing.assert_allclose(remove_delay(f, G, 7, TS), 1.0)
    p = stabilize(np.array([1.25, 0.5 + 0.9j, 0.3]))
    assert np.all(np.abs(p) < 1) and p[0] == pytest.approx(0.8) and p[2] == 0.3
    with pytest.raises(ValueError):
        remove_delay(f, G, -1, TS)


def test_identify_exact_frf_of_known_system(known_axis):
    f = np.geomspace(1.0, 12200.0, 300)
    frf = MeasuredFRF(f, known_axis.frequency_response(f), TS, "G_uz2stage")
    ident = identify_axis(frf, 5, 4, band_Hz=(10.0, 12000.0))
    assert ident.error["median_rel_error"] < 1e-5
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(ident.axis.A)),
                               np.sort_complex(np.linalg.eigvals(known_axis.A)), atol=1e-6)
    assert ident.dc_gain() == pytest.approx(0.8, rel=1e-5)
    # the delay goes back as the shift register of eq. (1); D = 0
    assert ident.axis.delay_samples == 4
    assert not ident.stage_model().D.any()


def test_identify_checks_arguments(known_axis):
    f = np.geomspace(10.0, 12000.0, 50)
    frf = MeasuredFRF(f, known_axis.frequency_response(f), TS)
    with pytest.raises(ValueError, match="delay_samples"):
        identify_axis(frf, 5, 0)
    with pytest.raises(ValueError, match="order"):
        identify_axis(frf, -3, 4)
    with pytest.raises(ValueError, match="sample period"):
        identify_axis(MeasuredFRF(f, frf.response, None), 5, 4)
    with pytest.raises(ValueError, match="Nyquist"):
        identify_axis(frf, 5, 4, Ts_s=80e-6)
    with pytest.raises(ValueError, match="no FRF points"):
        identify_axis(frf, 5, 4, band_Hz=(1.0, 5.0))


# ------------------------------------------------------------------ targets

@pytest.fixture(scope="module")
def real_x(shared_data):
    return load_frf(shared_data / "stage" / "npxy100a_x_frf.json")


@pytest.fixture(scope="module")
def real_ident(real_x):
    return identify_axis(real_x, 12, 9)


def test_real_x_axis_beats_the_published_fit(real_ident, real_x):
    """Order 12 + 9 samples delay: median relative error over 10 Hz-5 kHz <= 5 %.

    The stage's original authors reached 4.4 %, the default model (their fit) 3.8 %.
    """
    e = real_ident.error
    assert e["band_Hz"] == [10.0, 5000.0] and e["n_points"] == 261
    assert e["median_rel_error"] < 0.035
    # the same number from relative_error_stats on the saved axis
    G = real_ident.axis.frequency_response(real_x.freqs_Hz)
    assert relative_error_stats(G, real_x.response, real_x.freqs_Hz)["median_rel_error"] == \
        pytest.approx(e["median_rel_error"], rel=1e-9)
    assert real_ident.axis.order == 12 and real_ident.axis.delay_samples == 9
    assert real_ident.summary()["stable"]
    # the modes of the published fit: resonances near 365, 661, 860 and 1049 Hz
    lightly = [f for f, z in axis_modes(real_ident.axis.A, TS) if z < 0.1]
    for f_ref in (365, 661, 860, 1049):
        assert min(abs(f - f_ref) / f_ref for f in lightly) < 0.02
    assert real_ident.dc_gain() == pytest.approx(0.706, rel=0.02)


def test_real_x_model_round_trips_and_is_balanced(real_ident, tmp_path):
    path = tmp_path / "x.npz"
    save_model(real_ident.stage_model(), path)
    m = load_model(path)
    assert m.orders == {"x": 12} and m.axis("x").delay_samples == 9 and not m.D.any()
    np.testing.assert_allclose(m.axis("x").A, real_ident.axis.A)
    # balanced: equal diagonal gramians
    from scipy import linalg
    ax = m.axis("x")
    Wc = linalg.solve_discrete_lyapunov(ax.A, ax.B @ ax.B.T)
    Wo = linalg.solve_discrete_lyapunov(ax.A.T, ax.C.T @ ax.C)
    np.testing.assert_allclose(Wc, Wo, atol=1e-8 * np.max(Wc))
    # combine with the default model's y axis into the two-axis model of eq. (1)
    xy = with_axis(npxy100a(), m.axis("x"))
    assert xy.orders == {"x": 12, "y": 16} and xy.n_states == 12 + 9 + 16 + 10


def test_simulated_truth_recovers_the_resonances():
    """Swept sine on the truth plant (noise, drift, creep, 2.6 kHz mode, +1 % gain): every
    lightly damped mode of the default x axis within 2 %."""
    ident, sweep, truth = identify_simulated(axis="x", seed=1)
    assert sweep.max_du_V <= truth.config.du_max_V and sweep.max_u_V <= truth.config.u_max_V
    res = compare_resonances(ident.axis, npxy100a().axis("x"))
    assert [round(r["reference_Hz"]) for r in res] == [365, 661, 860, 1049]
    assert max(r["rel_error"] for r in res) < 0.02
    assert ident.error["median_rel_error"] < 0.03
    assert ident.axis.delay_samples == 10 and ident.axis.order == 12


def test_frf_json_and_csv_round_trip(tmp_path, known_axis):
    f = np.geomspace(10.0, 12000.0, 20)
    frf = MeasuredFRF(f, known_axis.frequency_response(f), TS, "G_uz2stage")
    save_frf_json(frf, tmp_path / "a.json")
    back = load_frf(tmp_path / "a.json")
    np.testing.assert_array_equal(back.response, frf.response)
    assert back.Ts_s == TS
    save_frf_csv(frf, tmp_path / "a.csv")
    back = load_frf(tmp_path / "a.csv")
    np.testing.assert_array_equal(back.freqs_Hz, f)
    np.testing.assert_array_equal(back.response, frf.response)
    assert not list(tmp_path.glob("*.part*"))
    with pytest.raises(ValueError, match=".json"):
        save_frf_json(frf, tmp_path / "a.txt")


def test_identify_negative_gain_system(known_axis):
    """A negative DC gain (phase pi at DC) is interpolated to DC correctly."""
    from afmscan.stage.axis import AxisModel

    neg = AxisModel("x", known_axis.A, known_axis.B, -known_axis.C, 4, TS)
    f = np.geomspace(1.0, 12200.0, 300)
    ident = identify_axis(MeasuredFRF(f, neg.frequency_response(f), TS), 5, 4, refine=False)
    assert ident.error["median_rel_error"] < 5e-3           # plain ERA: interpolation error only
    assert ident.dc_gain() == pytest.approx(-0.8, rel=2e-3)
