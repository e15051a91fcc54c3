import numpy as np
import pytest

from afmscan.control.fgm import fgm_data, fgm_solve
from afmscan.control.incremental import incremental_form, steady_state_map
from afmscan.control.mpc import MPCConfig, design_controller
from afmscan.control.reference_solvers import OSQPBoxSolver, solve_cvxpy, solve_daqp


@pytest.fixture(scope="module")
def ctrl(stage_model):
    """The default design."""
    return design_controller(stage_model)


def test_incremental_form_and_steady_state(stage_model):
    At, Bt, Ct = incremental_form(stage_model.A, stage_model.B, stage_model.C)
    assert At.shape == (50, 50) and Bt.shape == (50, 2) and Ct.shape == (2, 50)
    N_xi, N_u = steady_state_map(At, Bt, Ct)
    assert np.max(np.abs(N_u)) < 1e-9
    np.testing.assert_allclose(Ct @ N_xi, np.eye(2), atol=1e-10)
    np.testing.assert_allclose(At @ N_xi, N_xi, atol=1e-10)
    # the input state carries the steady input: u_ss = 1 / DC gain
    g = stage_model.dc_gains()
    assert N_xi[48, 0] == pytest.approx(1 / g["x"], rel=1e-9)


def _simulated_cost(a, z0, U):
    z, J = z0.copy(), 0.0
    for i in range(len(U)):
        J += z @ a.Q @ z + U[i] * a.R[0, 0] * U[i]
        z = a.At @ z + a.Bt[:, 0] * U[i]
    return J + z @ a.Qp @ z


def test_condensed_cost_equals_simulated_cost(ctrl):
    """Eq. (6a) equals eq. (5a) up to a term that does not depend on U."""
    a = ctrl.axis("x")
    rng = np.random.default_rng(0)
    z0 = rng.standard_normal(a.n_states)
    U1, U2 = rng.standard_normal((2, ctrl.config.horizon)) * 0.1
    dJ = _simulated_cost(a, z0, U1) - _simulated_cost(a, z0, U2)
    dJc = (0.5 * U1 @ a.H @ U1 + (a.Phi @ z0) @ U1) - (0.5 * U2 @ a.H @ U2 + (a.Phi @ z0) @ U2)
    assert dJ == pytest.approx(dJc, rel=1e-9)


def test_terminal_cost_solves_riccati(ctrl):
    a = ctrl.axis("y")
    P, A, B, Q, R = a.Qp, a.At, a.Bt, a.Q, a.R
    res = A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A) + Q - P
    assert np.max(np.abs(res)) < 1e-8 * np.max(np.abs(P))


def test_kappa_follows_from_the_tuning(ctrl):
    """kappa(H) = L / mu of the condensed Hessian, in the bracket the tuning's claims imply:
    at least the ratio of H's extreme diagonal entries (lambda_max >= max H_ii, lambda_min <=
    min H_ii), at most 1 + lambda_max(2 Gamma'QGamma) / (2 gamma) (H = 2 Gamma'QGamma + 2 gamma I),
    and small enough that J_max iterations certify a contraction of the initial error (the
    default's rationale, MPCConfig.J_max)."""
    from afmscan.studies.fgm_bounds import certified_contraction

    H, _, _ = ctrl.mimo_qp()
    w = np.linalg.eigvalsh(H)
    assert ctrl.kappa == pytest.approx(w[-1] / w[0], rel=1e-9)
    gamma = ctrl.config.gamma
    d = np.diag(H)
    G = H - 2 * gamma * np.eye(len(H))                    # 2 Gamma' Qbar Gamma, positive semidefinite
    assert np.linalg.eigvalsh(G)[0] >= -1e-9 * np.abs(G).max()
    assert d.max() / d.min() <= ctrl.kappa <= 1 + np.linalg.eigvalsh(G)[-1] / (2 * gamma) + 1e-9
    assert certified_contraction(ctrl.kappa, ctrl.config.J_max) < 1
    for a in ctrl.axes:
        w = np.linalg.eigvalsh(a.H)
        assert a.kappa == pytest.approx(w[-1] / w[0])
        assert a.kappa <= ctrl.kappa * (1 + 1e-12)      # the MIMO constants cover every block


def test_kappa_grows_with_the_horizon_at_the_default_gamma(stage_model, ctrl):
    """Why the default horizon is short: the same law (K does not depend on N, the terminal
    cost being the Riccati solution) at a growing kappa."""
    other = design_controller(stage_model, MPCConfig(horizon=12))
    assert other.kappa > 5 * ctrl.kappa
    for a, b in zip(ctrl.axes, other.axes):
        np.testing.assert_allclose(a.K, b.K, rtol=1e-6, atol=1e-9 * np.abs(a.K).max())


def test_mimo_qp_is_block_structured(ctrl):
    H, Phi, index = ctrl.mimo_qp()
    N = ctrl.config.horizon
    assert H.shape == (2 * N, 2 * N) and Phi.shape == (2 * N, 50)
    w = np.linalg.eigvalsh(H)
    assert w[-1] / w[0] == pytest.approx(ctrl.kappa, rel=1e-9)
    # x moves (even positions) do not couple to y moves
    assert not H[0::2, 1::2].any()
    assert not Phi[0::2][:, index[1]].any()


def _random_states(ctrl, n, seed=1, scale=6.0):
    rng = np.random.default_rng(seed)
    a = ctrl.axis("x")
    # error states of steps up to scale x 5 um (constraints active and inactive) and noise
    return [a.N_xi * s for s in rng.uniform(-scale, scale, n)] + [rng.standard_normal(a.n_states) * 0.05
                                                                  for _ in range(n)]


def test_fgm_converges_to_exact_solution(ctrl):
    a = ctrl.axis("x")
    N = ctrl.config.horizon
    n_active = 0
    for xi in _random_states(ctrl, 10):
        q = a.Phi @ xi
        exact = solve_daqp(a.H, q, a.du_max_V)
        U, its = fgm_solve(a.fgm, q, -a.du_max_V, a.du_max_V, np.zeros(N), J_max=2000)
        assert np.max(np.abs(U - exact)) <= 1e-8
        assert np.all(np.abs(U) <= a.du_max_V)
        n_active += np.any(np.abs(exact) >= a.du_max_V * (1 - 1e-9))
    assert n_active >= 5        # the test exercises the constraints


def test_reference_solvers_agree(ctrl):
    a = ctrl.axis("y")
    osqp = OSQPBoxSolver(a.H, a.du_max_V)
    for xi in _random_states(ctrl, 3, seed=4)[:3]:
        xi = np.resize(xi, a.n_states)
        q = a.Phi @ xi
        exact = solve_daqp(a.H, q, a.du_max_V)
        np.testing.assert_allclose(osqp.solve(q), exact, atol=1e-6)
        np.testing.assert_allclose(solve_cvxpy(a.H, q, a.du_max_V), exact, atol=1e-6)


@pytest.mark.parametrize("tuning, Js", [("default", (1, 2, 5, 10, 40)), ("paper-contrast", (5, 20, 80, 320, 2500))])
def test_fgm_error_falls_with_iterations(stage_model, tuning, Js):
    """Fig. 4's shape: the error to the exact solution falls with J (cold start, a 25 um step's
    first QP: constraints active), at a rate set by kappa."""
    c = design_controller(stage_model, MPCConfig.named(tuning))
    a = c.axis("x")
    q = a.Phi @ (a.N_xi * 5.0)
    exact = solve_daqp(a.H, q, a.du_max_V)
    assert np.any(np.abs(exact) >= a.du_max_V * (1 - 1e-9))
    N = c.config.horizon
    errs = [np.linalg.norm(fgm_solve(a.fgm, q, -a.du_max_V, a.du_max_V, np.zeros(N), J_max=J)[0] - exact)
            for J in Js]
    print(f"{tuning}: FGM cold-start error at J = {Js}:", ", ".join(f"{e:.2e}" for e in errs))
    assert all(e2 < e1 or e1 < 1e-12 for e1, e2 in zip(errs, errs[1:]))   # down to rounding
    assert errs[0] > 1e-3 and errs[-1] < 1e-9


def test_fgm_data_rejects_indefinite():
    with pytest.raises(ValueError, match="positive definite"):
        fgm_data(np.diag([1.0, -1.0]))


def test_bad_tuning_rejected(stage_model):
    with pytest.raises(ValueError):
        MPCConfig(gamma=0)
    with pytest.raises(ValueError):
        MPCConfig(horizon=0)
