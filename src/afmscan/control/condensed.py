"""Condensing the finite-horizon problem (5) into the box-constrained QP (6)."""

from __future__ import annotations

import numpy as np
from scipy import linalg

from .._shared.errors import InputError

__all__ = ["terminal_cost", "condense", "linear_gain"]


def terminal_cost(At, Bt, Q, R):
    """Terminal weight ``Q_p``: the stabilising solution of the discrete Riccati equation.

    Parameters
    ----------
    At, Bt : ndarray
        Incremental system (eq. 3).
    Q, R : ndarray
        Stage weights of eq. (5a).

    Returns
    -------
    Qp : ndarray
        Symmetric solution of ``Qp = A'QpA - A'QpB (R + B'QpB)^{-1} B'QpA + Q``.

    Raises
    ------
    ValueError
        When the Riccati equation has no stabilising solution for this tuning.
    """
    try:
        P = linalg.solve_discrete_are(At, Bt, Q, R)
    except (linalg.LinAlgError, ValueError) as exc:
        raise InputError(f"the discrete Riccati equation has no stabilising solution for this "
                         f"tuning ({exc}); increase the state weight or R") from None
    if not np.all(np.isfinite(P)):
        raise InputError("the discrete Riccati equation has no finite solution for this tuning")
    return 0.5 * (P + P.T)


def condense(At, Bt, Q, R, Qp, N):
    """Condensed Hessian and linear term of the QP (6).

    With ``U = [mu(0); ...; mu(N-1)]`` and ``z(0) = xi_e``, problem (5) equals
    ``1/2 U' H U + (Phi xi_e)' U`` plus a constant.

    Parameters
    ----------
    At, Bt : ndarray
        Incremental system, shapes (n, n), (n, m).
    Q, R, Qp : ndarray
        Stage state weight, stage input weight (m, m) and terminal weight.
    N : int
        Horizon.

    Returns
    -------
    H : ndarray, shape (N m, N m)
        Hessian, ``2 (Gamma' Qbar Gamma + Rbar)``.
    Phi : ndarray, shape (N m, n)
        ``2 Gamma' Qbar Omega``.

    References
    ----------
    Braker & Pao, eq. (5)-(6).
    """
    n, m = Bt.shape
    if N < 1:
        raise InputError("the horizon N must be at least 1")
    Omega = np.zeros((N * n, n))
    Gamma = np.zeros((N * n, N * m))
    Ak = np.eye(n)
    powers = [Ak]
    for _ in range(N):
        Ak = At @ Ak
        powers.append(Ak)
    for i in range(N):                     # z(i+1) = A^{i+1} z0 + sum_j A^{i-j} B mu(j)
        Omega[i * n:(i + 1) * n] = powers[i + 1]
        for j in range(i + 1):
            Gamma[i * n:(i + 1) * n, j * m:(j + 1) * m] = powers[i - j] @ Bt
    Qbar = linalg.block_diag(*([Q] * (N - 1) + [Qp]))
    Rbar = linalg.block_diag(*([R] * N))
    GQ = Gamma.T @ Qbar
    H = 2.0 * (GQ @ Gamma + Rbar)
    H = 0.5 * (H + H.T)
    Phi = 2.0 * GQ @ Omega
    return H, Phi


def linear_gain(H, Phi, m):
    """The unconstrained MPC law of eq. (7): ``Delta u = -K xi_e``, ``K = [I 0 ...] H^{-1} Phi``."""
    return np.linalg.solve(H, Phi)[:m]
