"""Exact solvers of the box-constrained QP (6), to check the FGM against.

``min 1/2 U'HU + q'U  s.t.  -du_max <= U <= du_max``. OSQP and CVXPY are runtime
dependencies; DAQP comes with the ``test`` extra.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from scipy import sparse

__all__ = ["solve_daqp", "solve_cvxpy", "OSQPBoxSolver"]


def solve_daqp(H, q, du_max, return_info=False):
    """Exact solution by DAQP (dual active set). Requires the ``daqp`` package.

    With ``return_info`` also DAQP's own report: ``solve_time`` and ``setup_time`` (seconds,
    measured inside the C library, so without Python's call overhead; the setup factors
    ``H`` on every call) and ``iterations``.
    """
    try:
        import daqp  # the reference solvers load only when one is asked for
    except ImportError:  # pragma: no cover - only without the test extra
        raise InputError("the DAQP reference solver needs 'pip install daqp'") from None
    n = H.shape[0]
    ub = np.full(n, float(du_max))
    x, fval, exitflag, info = daqp.solve(np.array(H, float, order="C"), np.array(q, float),  # writable copies
                                         np.zeros((0, n)), ub, -ub, np.zeros(n, dtype=np.intc))
    if exitflag < 1:
        raise RuntimeError(f"DAQP failed with exit flag {exitflag}")
    return (np.asarray(x), info) if return_info else np.asarray(x)


def solve_cvxpy(H, q, du_max):
    """Solution by CVXPY with the Clarabel interior-point solver at tight tolerances."""
    import cvxpy as cp  # cvxpy: ~1 s of import, only for this reference solver

    n = H.shape[0]
    U = cp.Variable(n)
    Hs = cp.psd_wrap(0.5 * (H + H.T))
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(U, Hs) + q @ U), [cp.abs(U) <= du_max])
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    if prob.status not in ("optimal", "optimal_inaccurate"):
        raise RuntimeError(f"CVXPY status {prob.status}")
    return np.asarray(U.value)


class OSQPBoxSolver:
    """OSQP set up once for a fixed ``H``; ``solve(q)`` updates the linear term and warm starts."""

    def __init__(self, H, du_max, eps=1e-9, check_termination=25):
        import osqp  # the reference solvers load only when one is asked for

        n = H.shape[0]
        self.n = n
        self._solver = osqp.OSQP()
        self._solver.setup(P=sparse.triu(sparse.csc_matrix(H), format="csc"), q=np.zeros(n),
                           A=sparse.identity(n, format="csc"), l=np.full(n, -du_max),
                           u=np.full(n, du_max), eps_abs=eps, eps_rel=eps, polishing=False,
                           verbose=False, warm_starting=True, check_termination=check_termination,
                           max_iter=20000)

    def solve(self, q):
        self._solver.update(q=np.asarray(q, float))
        res = self._solver.solve(raise_error=True)
        return np.asarray(res.x)
