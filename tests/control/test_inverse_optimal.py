"""Inverse optimal control (Section V-1): the LMI solution makes the designed gain LQR-optimal."""

import numpy as np
import pytest

from afmscan.control.inverse_optimal import (GAIN_TOL, PoleTargets, design_axis, inverse_optimal_weights,
                                             invariant_zeros, lqr_gain, mpc_state_weight, place_gain,
                                             require_feasible, target_poles)


@pytest.fixture(scope="module", params=["x", "y"])
def axis_design(request, stage_model):
    """The inverse-optimal design of each axis (the default weighting's Q)."""
    ax = stage_model.axis(request.param)
    return ax, design_axis(ax, PoleTargets())


def test_lmi_solution_satisfies_the_inverse_optimal_equations(axis_design):
    ax, r = axis_design
    A, B = np.asarray(ax.A), np.asarray(ax.B)
    assert r.feasible, r.status
    K, Q, P = r.K, r.Q, r.P
    Acl = A - B @ K
    # the Bellman/Lyapunov equation and the optimality condition of the paper's LMI problem.
    # P is the exact Lyapunov solution for the SDP's raw Q; the returned Q is its projection on
    # the PSD cone, which moves it by at most sqrt(n) |lambda_min(Q_raw)| (Frobenius). The SDP
    # solver's accuracy bounds that eigenvalue: SDP_REL_TOL of ||Q||.
    n = A.shape[0]
    SDP_REL_TOL = 1e-6
    neg = max(0.0, -r.residual["min_eig_Q_raw"])
    assert neg <= SDP_REL_TOL * np.linalg.norm(Q, 2)
    bell = Acl.T @ P @ Acl - P + K.T @ K + Q
    lyap_float = 100 * n * np.finfo(float).eps * np.linalg.norm(P) * (1 + np.linalg.norm(Acl, 2) ** 2)
    assert np.linalg.norm(bell) <= np.sqrt(n) * neg + lyap_float
    # the optimality equations are solved exactly (least squares over the null space, not by the
    # SDP solver): float error times the conditioning, far below the solver's tolerance
    assert np.linalg.norm(B.T @ P @ A - (1.0 + B.T @ P @ B) * K) <= 1e-6 * np.linalg.norm(K)
    # positive semidefinite to the resolution of eigvalsh (a few eps ||Q||; ||Q|| is 1e4-1e5)
    assert np.linalg.eigvalsh(Q)[0] >= -10 * np.finfo(float).eps * np.linalg.norm(Q, 2)
    assert np.linalg.eigvalsh(P)[0] > 0
    # detectability certificate: Q > A'P1A - P1
    assert np.linalg.eigvalsh(Q - (A.T @ r.P1 @ A - r.P1))[0] > 0
    # the LQR gain of (A, B, Q, R = 1) reproduces K
    # (within GAIN_TOL, the figure a stored weight must also meet: check_weights)
    K_lqr, _ = lqr_gain(A, B, Q, 1.0)
    assert np.linalg.norm(K_lqr - K) <= GAIN_TOL * np.linalg.norm(K)
    assert r.gain_rel_error < GAIN_TOL
    assert r.solver == "CLARABEL", r.status    # the accurate solver converges (SCS is the fallback)


def test_target_poles_damp_raise_and_cancel(axis_design):
    ax, r = axis_design
    t = PoleTargets()
    Ts = ax.Ts_s
    A, B, C = (np.asarray(m) for m in (ax.A, ax.B, ax.C))
    cl = np.linalg.eigvals(A - B @ r.K)
    np.testing.assert_allclose(np.sort_complex(cl), np.sort_complex(r.target_poles), atol=1e-6)
    s = np.log(cl.astype(complex)) / Ts
    zeta = -s.real / np.abs(s)
    assert zeta.min() >= t.zeta - 1e-6                 # every resonance damped to zeta 0.7
    # the low real pole sits on the real zero below 1 (cancellation)
    z = invariant_zeros(A, B, C)
    zr = z[(np.abs(z.imag) < 1e-9) & (z.real > 0.99) & (z.real < 1)].real
    assert zr.size == 1
    assert np.min(np.abs(cl - zr[0])) < 1e-8
    # every open-loop resonance below dominant_Hz is raised by freq_scale
    so = np.log(np.linalg.eigvals(A).astype(complex)) / Ts
    fo = np.abs(so[so.imag > 1e-6]) / (2 * np.pi)
    f = np.abs(s) / (2 * np.pi)
    dom = fo[fo < t.dominant_Hz]
    assert dom.size >= 1
    for f0 in dom:
        assert np.min(np.abs(f - t.freq_scale * f0)) < 1e-3 * f0


def test_an_lqr_gain_is_recovered_from_its_inverse_problem(stage_model):
    ax = stage_model.axis("y")
    A, B, C = (np.asarray(m) for m in (ax.A, ax.B, ax.C))
    Q0 = 50.0 * C.T @ C + 0.1 * np.eye(A.shape[0])
    K, _ = lqr_gain(A, B, Q0, 1.0)
    r = inverse_optimal_weights(A, B, K, 1.0, name="y")
    assert r.feasible, r.status
    assert r.gain_rel_error < 1e-4
    assert np.trace(r.Q) <= np.trace(Q0) * (1 + 1e-6)   # the smallest weight, not Q0 itself


def test_no_solution_is_reported_and_raises():
    # slowing a stable scalar-like mode down is never LQR-optimal
    A = np.diag([0.9, 0.5])
    B = np.array([[1.0], [1.0]])
    K = place_gain(A, B, [0.97, 0.5])
    r = inverse_optimal_weights(A, B, K, 1.0, name="toy")
    assert not r.feasible
    assert r.summary()["feasible"] is False
    with pytest.raises(ValueError, match="no Q >= 0"):
        require_feasible({"toy": r})


def test_eq8_weight_layout(stage_model):
    ax = stage_model.axis("x")
    Q = mpc_state_weight(ax, np.eye(ax.order), input_state_weight=0.0)
    n, nd = ax.order, ax.delay_samples
    assert Q.shape == (n + nd + 1, n + nd + 1)
    assert np.array_equal(Q[:n, :n], np.eye(n)) and not Q[n:].any() and not Q[:, n:].any()
    assert mpc_state_weight(ax, np.eye(n), 1.0)[-1, -1] == 1.0
    with pytest.raises(ValueError):
        mpc_state_weight(ax, np.eye(n + 1))


def test_target_poles_are_conjugate_closed(stage_model):
    p = target_poles(stage_model.axis("y"), PoleTargets(zeta=0.5, freq_scale=1.2))
    assert len(p) == stage_model.axis("y").order
    np.testing.assert_allclose(np.sort_complex(p), np.sort_complex(p.conj()), atol=1e-12)
    assert np.max(np.abs(p)) < 1
    with pytest.raises(ValueError):
        PoleTargets(zeta=1.2)
