"""The incremental (Delta-u) form of eq. (3) and the steady-state map of eq. (4)."""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError

__all__ = ["incremental_form", "steady_state_map"]


def incremental_form(A, B, C):
    """Augment ``(A, B, C)`` with ``xi_u(k) = u(k-1)`` so that the input is ``Delta u``.

    Parameters
    ----------
    A, B, C : ndarray
        Plant of eq. (1), shapes (n, n), (n, m), (p, n).

    Returns
    -------
    At, Bt, Ct : ndarray
        ``At = [[A, B], [0, I]]``, ``Bt = [[B], [I]]``, ``Ct = [C, 0]`` (eq. 3a-3b), with
        ``n + m`` states.

    References
    ----------
    Braker & Pao, eq. (3).
    """
    A, B, C = (np.asarray(M, float) for M in (A, B, C))
    n, m = B.shape
    p = C.shape[0]
    At = np.block([[A, B], [np.zeros((m, n)), np.eye(m)]])
    Bt = np.vstack([B, np.eye(m)])
    Ct = np.hstack([C, np.zeros((p, m))])
    return At, Bt, Ct


def steady_state_map(At, Bt, Ct):
    """Solve eq. (4) for ``N_xi`` (and ``N_u``, which must vanish).

    Parameters
    ----------
    At, Bt, Ct : ndarray
        Incremental system of eq. (3).

    Returns
    -------
    N_xi : ndarray, shape (n_states, n_outputs)
        Steady state ``xi_ss = N_xi nu_r`` for a reference ``nu_r``.
    N_u : ndarray, shape (n_inputs, n_outputs)
        Steady increment, zero up to rounding for the incremental form.

    Raises
    ------
    ValueError
        If the system matrix of eq. (4) is singular (e.g. an axis has zero DC gain).

    References
    ----------
    Braker & Pao, eq. (4).
    """
    n = At.shape[0]
    m = Bt.shape[1]
    p = Ct.shape[0]
    M = np.block([[np.eye(n) - At, -Bt], [Ct, np.zeros((p, m))]])
    rhs = np.vstack([np.zeros((n, p)), np.eye(p)])
    try:
        sol = np.linalg.solve(M, rhs)
    except np.linalg.LinAlgError:
        raise InputError("eq. (4) has no unique solution: the stage model has a zero DC gain "
                         "or an integrator") from None
    return sol[:n], sol[n:]
