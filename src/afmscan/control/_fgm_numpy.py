"""Plain-numpy twin of :mod:`afmscan.control._fgm_kernel` (the same functions, readable).

``fgm_solve`` is Algorithm 1 line by line; ``fgm_batch`` has the kernel's signature, and
``fgm_pair_batch`` that of the unrolled two-axis kernel
(:func:`afmscan.control._fgm_unrolled.fgm_pair_batch`).
"""

from __future__ import annotations

import numpy as np

from .fgm_data import FGMData

__all__ = ["fgm_solve", "shift_warm_start", "fgm_batch", "fgm_pair_batch"]


def fgm_solve(data, q, lb, ub, U0, J_max=20, tol=0.0):
    """Solve ``min 1/2 U'HU + q'U  s.t.  lb <= U <= ub`` by Algorithm 1.

    Parameters
    ----------
    data : FGMData
        From :func:`afmscan.control.fgm.fgm_data`.
    q : ndarray
        Linear term, ``Phi xi_e`` in eq. (6a).
    lb, ub : ndarray or float
        Box bounds (``-du_max``, ``du_max``).
    U0 : ndarray
        Initial iterate (projected onto the box first).
    J_max : int
        Iterations (Algorithm 1 runs exactly ``J_max`` when ``tol`` is 0).
    tol : float
        Optional early exit when ``max |U_{j+1} - U_j| <= tol``.

    Returns
    -------
    U : ndarray
        The last iterate ``Delta U_{J}``.
    iterations : int

    References
    ----------
    Braker & Pao, Algorithm 1; Jerez et al. (2014).
    """
    f = data.inv_L * np.asarray(q, float)                    # line 1
    U = np.clip(np.asarray(U0, float), lb, ub)
    v = U.copy()
    j = 0
    for j in range(1, int(J_max) + 1):
        t = data.M @ v - f                                   # line 3
        U_new = np.clip(t, lb, ub)                           # line 4: projection
        v = (1.0 + data.beta) * U_new - data.beta * U        # line 5: momentum
        step = np.max(np.abs(U_new - U)) if tol > 0 else np.inf
        U = U_new
        if step <= tol:
            break
    return U, j


def shift_warm_start(U, m):
    """Warm start for the next sample: drop the first move, repeat the last."""
    U = np.asarray(U)
    return np.concatenate([U[m:], U[-m:]])


def fgm_batch(Mf, invL, beta, Q, du_max, U0, J_max, tol):
    """Twin of :func:`afmscan.control._fgm_kernel.fgm_batch` (same arguments and results)."""
    data = FGMData(np.asarray(Mf), float(invL), float(beta), 1.0 / float(invL), np.nan)
    n_qp, N = np.shape(Q)
    U = np.empty((n_qp, N))
    its = np.empty(n_qp, np.int64)
    for k in range(n_qp):
        U[k], its[k] = fgm_solve(data, Q[k], -du_max, du_max, U0[k], J_max, tol)
    return U, its


def fgm_pair_batch(M, invL, beta, Q, du, U0, J):
    """Twin of :func:`afmscan.control._fgm_unrolled.fgm_pair_batch`: per axis ``a``, Algorithm 1
    with ``M[a]``, ``invL[a]``, ``beta[a]`` and bound ``du[a]`` on ``Q[:, a]`` from ``U0[:, a]``."""
    Q = np.asarray(Q, float)
    n_qp, m, N = Q.shape
    U = np.empty((n_qp, m, N))
    for a in range(m):
        data = FGMData(np.asarray(M[a]), float(invL[a]), float(beta[a]), 1.0 / float(invL[a]), np.nan)
        for k in range(n_qp):
            U[k, a], _ = fgm_solve(data, Q[k, a], -du[a], du[a], U0[k][a], J)
    return U
