
import numpy as np
import pytest

from afmscan.stage import load_model, save_model
from afmscan.stage.axis import axis_modes, delay_block
from afmscan.stage.frf_io import load_frf, relative_error_stats
from afmscan.stage.npxy100a import npxy100a_x_zpk
from afmscan.stage.realization import balanced_realization, modal_realization


def test_dimensions_and_eq1_structure(stage_model):
    m = stage_model
    assert m.n_states == 48 and m.A.shape == (48, 48)
    assert m.B.shape == (48, 2) and m.C.shape == (2, 48) and not m.D.any()
    assert m.orders == {"x": 12, "y": 16}
    sx, sy = m.axis_slice("x"), m.axis_slice("y")
    assert (sx.start, sx.stop, sy.start, sy.stop) == (0, 22, 22, 48)
    # decoupled: no off-diagonal blocks
    assert not m.A[sx, sy].any() and not m.A[sy, sx].any()
    for name, s in (("x", sx), ("y", sy)):
        ax = m.axis(name)
        n, nd = ax.order, ax.delay_samples
        blk = m.A[s, s]
        assert nd == 10
        np.testing.assert_array_equal(blk[n:, n:], np.eye(nd, k=1))   # S: left shift
        assert not blk[n:, :n].any()
        np.testing.assert_array_equal(blk[:n, n], ax.B[:, 0])          # Psi = [B 0]
        assert not blk[:n, n + 1:].any()
        b = m.B[s, m.axis_names.index(name)]
        assert b[-1] == 1 and not b[:-1].any()                          # e_{n_d}
        assert not m.C[m.axis_names.index(name), s][n:].any()


def test_delay_chain_is_ten_samples(stage_model):
    """An impulse on u moves through the 10-sample register, then the axis' own dynamics.

    The published x model is z^-9 G(z) with G of relative degree 3, i.e. the first
    non-zero output sample is sample 12.
    """
    m = stage_model
    x = np.zeros(m.n_states)
    u = m.B[:, 0]                           # unit impulse u_x(0) = 1
    outs = []
    for k in range(14):                     # outs[k] = y_x(k)
        outs.append((m.C @ x)[0])
        x = m.A @ x + (u if k == 0 else 0)
    outs = np.abs(outs)
    assert np.all(outs[:11] == 0)           # in the shift register (y(1)..y(10))
    assert outs[11] < 1e-12                 # C B = 0 up to rounding
    assert outs[12] == pytest.approx(9.3035e-4, rel=1e-4)   # published gain: z^-9 G, G of rel. degree 3


def test_dc_gains_and_stability(stage_model):
    g = stage_model.dc_gains()
    assert g["x"] == pytest.approx(0.706, abs=5e-4)
    assert g["y"] == pytest.approx(0.68, rel=1e-9)
    assert np.max(np.abs(np.linalg.eigvals(stage_model.A))) < 1


def test_x_axis_modes_are_the_published_ones(stage_model):
    modes = axis_modes(stage_model.axis("x").A, stage_model.Ts_s)
    freqs = [f for f, z in modes]
    for f_ref in (24, 342, 365, 661, 860, 1032, 1049):
        assert min(abs(f - f_ref) for f in freqs) < 1.0
    lightly = [(f, z) for f, z in modes if z < 0.3]
    assert lightly[0][0] == pytest.approx(365.4, abs=0.5)
    assert lightly[0][1] == pytest.approx(0.023, abs=0.001)


def test_y_axis_lower_and_less_damped(stage_model):
    fx = stage_model.facts()["first_resonance_Hz"]
    assert fx["y"] < fx["x"]
    zx = min(z for f, z in axis_modes(stage_model.axis("x").A, stage_model.Ts_s))
    zy = min(z for f, z in axis_modes(stage_model.axis("y").A, stage_model.Ts_s))
    assert zy < zx


def test_realisation_is_balanced_and_matches_zpk():
    z, p, k = npxy100a_x_zpk()
    A, B, C = modal_realization(z, p, k)
    f = np.array([5.0, 100.0, 365.0, 900.0, 3000.0])
    zz = np.exp(2j * np.pi * f * 40e-6)
    G_ref = k * np.prod(zz[:, None] - z, 1) / np.prod(zz[:, None] - p, 1)
    G = np.array([(C @ np.linalg.solve(q * np.eye(len(p)) - A, B))[0, 0] for q in zz])
    np.testing.assert_allclose(G, G_ref, rtol=1e-9)
    Ab, Bb, Cb, hsv = balanced_realization(A, B, C)
    from scipy import linalg
    Wc = linalg.solve_discrete_lyapunov(Ab, Bb @ Bb.T)
    Wo = linalg.solve_discrete_lyapunov(Ab.T, Cb.T @ Cb)
    np.testing.assert_allclose(Wc, np.diag(hsv), atol=1e-9 * hsv[0])
    np.testing.assert_allclose(Wo, np.diag(hsv), atol=1e-9 * hsv[0])


def test_states_of_comparable_size(stage_model):
    """Step response states stay within a few orders of magnitude (the conditioning pitfall)."""
    ax = stage_model.axis("x")
    x_ss = np.linalg.solve(np.eye(ax.order) - ax.A, ax.B[:, 0])
    assert np.max(np.abs(x_ss)) / np.max(np.abs(ax.C)) < 1e3


def test_save_load_round_trip(tmp_path, stage_model):
    path = tmp_path / "m.npz"
    save_model(stage_model, path)
    raw = np.load(path)
    for key in ("A", "B", "C", "D", "Ts"):
        assert key in raw
    assert raw["A"].shape == (48, 48)
    m2 = load_model(path)
    np.testing.assert_array_equal(m2.A, stage_model.A)
    np.testing.assert_array_equal(m2.B, stage_model.B)
    np.testing.assert_array_equal(m2.C, stage_model.C)
    assert m2.Ts_s == stage_model.Ts_s and m2.du_max_V == stage_model.du_max_V
    assert m2.orders == stage_model.orders


def test_load_rejects_wrong_dimensions(tmp_path, stage_model):
    path = tmp_path / "bad.npz"
    np.savez(path, A=np.eye(5), B=np.ones((5, 2)), C=np.ones((2, 5)), Ts=4e-5,
             orders=np.array([12, 16]), delay_samples=np.array([10, 10]))
    with pytest.raises(ValueError, match="expected A 48x48"):
        load_model(path)


def test_load_rejects_broken_delay_structure(tmp_path, stage_model):
    path = tmp_path / "bad.npz"
    A = np.array(stage_model.A)
    A[15, 16] = 0.5   # break the shift register of the x axis
    np.savez(path, A=A, B=stage_model.B, C=stage_model.C, Ts=4e-5,
             orders=np.array([12, 16]), delay_samples=np.array([10, 10]))
    with pytest.raises(ValueError, match="delay-register"):
        load_model(path)


def test_model_is_immutable(stage_model):
    with pytest.raises(ValueError):
        stage_model.A[0, 0] = 1.0
    with pytest.raises(Exception):
        stage_model.du_max_V = 1.0


def test_x_axis_matches_measured_frf(shared_data, stage_model):
    frf = load_frf(shared_data / "stage" / "npxy100a_x_frf.json")
    G = stage_model.axis("x").frequency_response(frf.freqs_Hz)
    stats = relative_error_stats(G, frf.response, frf.freqs_Hz, (10.0, 5000.0))
    assert stats["median_rel_error"] <= 0.10
    assert stats["n_points"] > 100


def test_delay_block_shapes():
    A, B = delay_block(np.array([[0.5]]), np.array([[2.0]]), 3)
    np.testing.assert_array_equal(A, [[0.5, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0]])
    np.testing.assert_array_equal(B[:, 0], [0, 0, 0, 1])
