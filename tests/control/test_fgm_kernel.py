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


@st.composite
def axis_pair_qps(draw, N):
    """Two axes' QPs with shared L, mu (as the stage's MIMO constants), a few per draw."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    Hs = []
    for _ in range(2):
        Qo, _ = np.linalg.qr(rng.standard_normal((N, N)))
        w = np.geomspace(1.0, draw(st.floats(1.0, 300.0)), N)
        Hs.append(0.5 * ((Qo * w) @ Qo.T + ((Qo * w) @ Qo.T).T))
    L = max(np.linalg.eigvalsh(H)[-1] for H in Hs)
    mu = min(np.linalg.eigvalsh(H)[0] for H in Hs)
    datas = [fgm_data(H, L, mu) for H in Hs]
    du = np.array([draw(st.floats(0.01, 1.0)), draw(st.floats(0.01, 1.0))])
    Q = rng.standard_normal((3, 2, N)) * draw(st.floats(0.01, 10.0))
    U0 = rng.uniform(-2, 2, (3, 2, N)) * du[None, :, None]
    return datas, Q, du, U0


@FAST
@given(st.data(), st.integers(1, 40))
def test_unrolled_two_axis_fgm_matches_the_generic_loop_and_the_twin(data, J):
    """Every unrolled horizon (and one that is not) gives the generic loop's and the numpy
    twin's iterates, axis by axis."""
    from afmscan.control._fgm_kernel import fgm_pair_generic
    from afmscan.control._fgm_unrolled import HORIZONS
    from afmscan.control.fgm import fgm_solve_axes_batch

    for N in HORIZONS + (5,):
        datas, Q, du, U0 = data.draw(axis_pair_qps(N))
        U = fgm_solve_axes_batch(datas, Q, du, U0, J)
        Un = fgm_solve_axes_batch(datas, Q, du, U0, J, backend="numpy")
        M = np.stack([d.M for d in datas])
        invL = np.array([d.inv_L for d in datas])
        beta = np.array([d.beta for d in datas])
        for k in range(len(Q)):
            Ug = np.clip(U0[k], -du[:, None], du[:, None])
            fgm_pair_generic(M, invL, beta, Q[k], du, Ug, J)
            scale = max(1.0, np.abs(Q[k]).max())
            np.testing.assert_allclose(U[k], Ug, rtol=0, atol=1e-12 * scale)
            np.testing.assert_allclose(U[k], Un[k], rtol=0, atol=1e-12 * scale)
        assert np.all(np.abs(U) <= du[None, :, None] * (1 + 1e-12))


def test_generated_module_is_current():
    """The committed _fgm_unrolled.py is what the generator writes, and the closed-loop kernel
    calls every horizon it has."""
    import inspect
    import pathlib

    from afmscan.control import _fgm_unrolled
    from afmscan.control._fgm_codegen import UNROLLED_HORIZONS, generate_source
    from afmscan.sim import _loop_kernel

    assert pathlib.Path(_fgm_unrolled.__file__).read_text(encoding="utf-8") == generate_source()
    assert _fgm_unrolled.HORIZONS == UNROLLED_HORIZONS == _loop_kernel.UNROLLED
    src = inspect.getsource(_loop_kernel.run_block.py_func)
    for N in UNROLLED_HORIZONS:
        assert f"fgm_pair_{N}(" in src and f"N == {N}" in src
