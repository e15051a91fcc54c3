"""Reference preview over the horizon: Psi and K_delta against the horizon's cost written out."""

import numpy as np
import pytest

from afmscan.control import MPCConfig, design_controller
from afmscan.control.preview import closed_loop_moments, preview_matrix, ramp_lag_samples


@pytest.fixture(scope="module", params=[4, 7], ids=["N4", "N7"])
def ctrl(request, stage_model):
    return design_controller(stage_model, MPCConfig(horizon=request.param))


def _explicit_qp(a, z0, delta):
    """Hessian and linear term of the horizon's cost, built by running the error dynamics
    ``z(i+1) = A z(i) + B mu(i) - N_xi delta(i)`` (no condensing formula involved)."""
    N = len(delta)

    def cost(U):
        z, J = z0.copy(), 0.0
        for i in range(N):
            z = a.At @ z + a.Bt[:, 0] * U[i] - a.N_xi * delta[i]
            J += z @ (a.Q if i < N - 1 else a.Qp) @ z + a.R[0, 0] * U[i] ** 2
        return J

    E = np.eye(N)
    g = np.array([(cost(e) - cost(-e)) / 2 for e in E])          # exact for a quadratic
    c0 = cost(np.zeros(N))
    H = np.array([[cost(E[i] + E[j]) - cost(E[i]) - cost(E[j]) + c0 for j in range(N)] for i in range(N)])
    return H, g


def test_steady_state_map_is_a_fixed_point(ctrl):
    """A N_xi = N_xi (eq. 4 with N_u = 0): what lets d_hat cancel from the preview."""
    for a in ctrl.axes:
        np.testing.assert_allclose(a.At @ a.N_xi, a.N_xi, rtol=0, atol=1e-12 * np.abs(a.N_xi).max())


def test_linear_term_is_phi_xi_minus_psi_delta(ctrl):
    rng = np.random.default_rng(0)
    for a in ctrl.axes:
        N = ctrl.config.horizon
        for _ in range(3):
            z0 = rng.standard_normal(a.n_states) * 0.05
            delta = rng.standard_normal(N) * 0.01
            H, g = _explicit_qp(a, z0, delta)
            np.testing.assert_allclose(H, a.H, rtol=1e-9, atol=1e-9 * np.abs(a.H).max())
            q = a.Phi @ z0 - a.Psi @ delta
            np.testing.assert_allclose(g, q, rtol=0, atol=1e-9 * np.abs(q).max())


def test_preview_gain_is_the_first_move_of_the_unconstrained_solution(ctrl):
    """K_delta of the linear law = row 0 of the unconstrained QP's solution with preview."""
    rng = np.random.default_rng(1)
    for a in ctrl.axes:
        N = ctrl.config.horizon
        z0 = rng.standard_normal(a.n_states) * 0.05
        delta = rng.standard_normal(N) * 0.01
        H, g = _explicit_qp(a, z0, delta)
        U = -np.linalg.solve(H, g)
        assert U[0] == pytest.approx(-a.K @ z0 + a.K_preview @ delta, rel=1e-8, abs=1e-12)
        # and on the increments alone (z0 = 0): the first row of H^-1 Psi
        H0, g0 = _explicit_qp(a, np.zeros(a.n_states), delta)
        assert -np.linalg.solve(H0, g0)[0] == pytest.approx(a.K_preview @ delta, rel=1e-8, abs=1e-14)


def test_preview_matrix_refuses_a_two_input_model(ctrl):
    from afmscan._shared.errors import InputError

    a = ctrl.axes[0]
    with pytest.raises(InputError, match="one axis"):
        preview_matrix(a.At, np.hstack([a.Bt, a.Bt]), a.Q, a.Qp, a.N_xi, 4)


def _nominal_ramp_lag(a, preview, n=6000):
    """Lag (samples) of the nominal state-feedback loop behind a unit ramp, simulated."""
    N = len(a.K_preview)
    r = np.arange(n + N + 1, dtype=float)
    xi = np.zeros(a.n_states)
    KN = a.K @ a.N_xi
    for k in range(n):
        du = -a.K @ xi + KN * r[k] + (a.K_preview @ np.diff(r[k:k + N + 1]) if preview else 0.0)
        xi = a.At @ xi + a.Bt[:, 0] * du
    return r[n] - a.Ct[0] @ xi


def test_ramp_lag_closed_form_matches_a_simulated_ramp(ctrl):
    for a in ctrl.axes:
        for preview in (False, True):
            lag = ramp_lag_samples(a, preview)
            assert _nominal_ramp_lag(a, preview) == pytest.approx(lag, abs=1e-6)
            assert closed_loop_moments(a, preview, 8000)[0] == pytest.approx(lag, abs=1e-6)


def test_preview_shorter_than_the_delay_is_a_lead_of_n_samples(ctrl, stage_model):
    """With N <= n_d the horizon's moves reach the output only after it: the preview tracks
    r(k + N), so it cuts the ramp lag by exactly N samples (and no more)."""
    N = ctrl.config.horizon
    for a in ctrl.axes:
        assert N <= a.delay_samples
        cut = ramp_lag_samples(a, False) - ramp_lag_samples(a, True)
        assert cut == pytest.approx(N, abs=1e-6)
        assert 40 < ramp_lag_samples(a, False) < 80          # ~2-3 ms on this stage
