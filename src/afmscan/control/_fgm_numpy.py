"""Plain-numpy twin of :mod:`afmscan.control._fgm_kernel` (the same functions, readable).

``fgm_solve`` is Algorithm 1 line by line; ``fgm_batch`` has the kernel's signature.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fgm_solve", "shift_warm_start", "fgm_batch"]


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
    from .fgm import FGMData

    data = FGMData(np.asarray(Mf), float(invL), float(beta), 1.0 / float(invL), np.nan)
    n_qp, N = np.shape(Q)
    U = np.empty((n_qp, N))
    its = np.empty(n_qp, np.int64)
    for k in range(n_qp):
        U[k], its[k] = fgm_solve(data, Q[k], -du_max, du_max, U0[k], J_max, tol)
    return U, its
