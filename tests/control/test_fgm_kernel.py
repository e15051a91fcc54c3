"""The FGM (Algorithm 1): numba kernel = numpy twin, iterates in the box, convergence to the exact QP (hypothesis)."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from afmscan.control.fgm import fgm_data, fgm_solve, fgm_solve_batch
from afmscan.control.reference_solvers import solve_daqp

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def box_qps(draw):
    n = draw(st.integers(2, 16))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    cond = draw(st.floats(1.0, 300.0))
    w = np.geomspace(1.0, cond, n)
    Qo, _ = np.linalg.qr(A)
    H = (Qo * w) @ Qo.T
    q = rng.standard_normal(n) * draw(st.floats(0.01, 10.0))
    du = draw(st.floats(0.01, 1.0))
    U0 = rng.uniform(-2, 2, n) * du
    return 0.5 * (H + H.T), q, du, U0


@FAST
@given(box_qps(), st.integers(1, 60))
def test_fgm_iterates_stay_in_the_box(qp, J):
    H, q, du, U0 = qp
    d = fgm_data(H)
    U, _ = fgm_solve(d, q, -du, du, U0, J_max=J)
    assert np.all(np.abs(U) <= du * (1 + 1e-12))
    Uk, _ = fgm_solve_batch(d, q[None, :], du, U0[None, :], J)
    assert np.all(np.abs(Uk) <= du * (1 + 1e-12))
    np.testing.assert_allclose(Uk[0], U, rtol=0, atol=1e-10 * max(1.0, np.abs(q).max()))


@FAST
@given(box_qps())
def test_fgm_with_many_iterations_matches_the_exact_solver(qp):
    H, q, du, U0 = qp
    d = fgm_data(H)
    J = int(40 * np.sqrt(d.kappa) * 8) + 50          # (1 - 1/sqrt(kappa))^J < 1e-12
    U, _ = fgm_solve(d, q, -du, du, U0, J_max=J)
    exact = solve_daqp(H, q, du)
    assert np.max(np.abs(U - exact)) <= 1e-8 * max(1.0, np.abs(exact).max())
