"""Reference preview over the MPC's horizon: the future setpoints enter the QP's linear term.

With a moving reference the error state of the horizon is ``z(i) = xi(k+i) - N_xi r_e(k+i)``
(``r_e = r - d_hat``, the disturbance estimate held over the horizon). Eq. (4) with
``N_u = 0`` gives ``A N_xi = N_xi``, so

    z(i+1) = A z(i) + B mu(i) - N_xi delta(i),      delta(i) = r(k+i+1) - r(k+i)

(``d_hat`` cancels), and with ``Z = [z(1); ...; z(N)] = Omega z(0) + Gamma U - Lambda delta``,
``Lambda[i, j] = A^{i-j} N_xi`` for ``j <= i``, the cost of eq. (5) becomes

    1/2 U' H U + U' (Phi xi_e - Psi delta),        Psi = 2 Gamma' Qbar Lambda   (N x N).

``H``, and with it the FGM's constants and kappa(H), do not change: only the linear term
gains ``-Psi delta``. The unconstrained law (eq. 7) becomes ``Delta u = -K xi_e + K_delta
delta`` with ``K_delta = [1 0 ... 0] H^{-1} Psi``. With a constant setpoint ``delta = 0`` and
both are the controller without preview.

The horizon's cost pulls the state to the *static* equilibrium ``N_xi r(k+i)``, and its
terminal cost assumes the reference stops after ``N`` samples, so a ramp still lags:
:func:`ramp_lag_samples` gives that lag of the nominal closed loop in closed form, which is
the time advance the scan feeds its reference by (``afmscan.sim.reference_feed``).
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from .._shared.errors import InputError

__all__ = ["preview_matrix", "preview_gain", "ramp_lag_samples", "closed_loop_moments"]


def preview_matrix(At, Bt, Q, Qp, N_xi, N):
    """The matrix ``Psi`` of the preview term ``-Psi delta`` in the QP's linear term.

    Parameters
    ----------
    At, Bt : ndarray
        Incremental system of one axis (eq. 3), shapes (n, n), (n, 1).
    Q, Qp : ndarray
        Stage and terminal state weights of eq. (5a), (n, n).
    N_xi : ndarray, shape (n,)
        Steady-state map of eq. (4) (``A N_xi = N_xi``).
    N : int
        Horizon.

    Returns
    -------
    Psi : ndarray, shape (N, N)
        ``2 Gamma' Qbar Lambda``: row ``i`` is move ``mu(i)``, column ``j`` is the increment
        ``delta(j) = r(k+j+1) - r(k+j)``.

    Raises
    ------
    InputError
        For a single-input axis model of the wrong shape, or ``N < 1``.

    References
    ----------
    Braker & Pao, eq. (3)-(6), with the reference of eq. (4) moving over the horizon.
    """
    At, Bt, Q, Qp = (np.asarray(M, float) for M in (At, Bt, Q, Qp))
    Nxi = np.asarray(N_xi, float).reshape(-1)
    n = At.shape[0]
    if Bt.shape != (n, 1) or Nxi.shape != (n,):
        raise InputError(f"preview_matrix needs one axis: Bt of shape ({n}, 1) and N_xi of length {n}")
    if int(N) < 1:
        raise InputError("the horizon N must be at least 1")
    N = int(N)
    powers = [np.eye(n)]
    for _ in range(N):
        powers.append(At @ powers[-1])
    Gamma = np.zeros((N * n, N))
    Lam = np.zeros((N * n, N))
    for i in range(N):                     # z(i+1) = ... + sum_j A^{i-j} (B mu(j) - N_xi delta(j))
        for j in range(i + 1):
            Gamma[i * n:(i + 1) * n, j] = powers[i - j] @ Bt[:, 0]
            Lam[i * n:(i + 1) * n, j] = powers[i - j] @ Nxi
    Qbar = linalg.block_diag(*([Q] * (N - 1) + [Qp]))
    return 2.0 * Gamma.T @ Qbar @ Lam


def preview_gain(H, Psi):
    """``K_delta = [1 0 ... 0] H^{-1} Psi``: the linear law's gain on the future increments."""
    return np.linalg.solve(np.asarray(H, float), np.asarray(Psi, float))[0]


def _closed_loop(axis, preview):
    """The nominal closed loop of one axis under its linear law: ``(A - B K, B, C)`` and the
    gain on a unit ramp's increments (``sum K_delta`` with preview, 0 without)."""
    A, B, C = axis.At, axis.Bt[:, 0], axis.Ct[0]
    Acl = A - np.outer(B, axis.K)
    s = float(np.sum(axis.K_preview)) if preview else 0.0
    return Acl, B, C, s


def ramp_lag_samples(axis, preview=False):
    """Lag, in samples, of the nominal closed loop of one axis behind a ramp.

    The unconstrained law (eq. 7, the converged MPC away from its bounds) on the design
    model, state known: a ramp ``r(k) = v k`` gives in steady state ``xi(k) = N_xi v k + b``
    with ``(I - A + B K) b = v (B sum(K_delta) - N_xi)``, so the output ``y = C xi`` follows
    ``v (k - lag)`` with ``lag = C (I - A + B K)^{-1} (N_xi - B sum(K_delta))``. It is also
    the mean delay (first moment of the impulse response) of the closed loop from the
    reference to the output, the time advance that makes a ramp's error vanish.

    Parameters
    ----------
    axis : AxisController
    preview : bool
        The law with the preview gain ``K_delta`` (every future increment equal to ``v``).

    Returns
    -------
    float
    """
    Acl, B, C, s = _closed_loop(axis, preview)
    n = Acl.shape[0]
    b = np.linalg.solve(np.eye(n) - Acl, np.asarray(axis.N_xi, float) - B * s)
    return float(C @ b)


def closed_loop_moments(axis, preview=False, n_samples=20000):
    """Mean delay and second central moment of the reference-to-output impulse response.

    The nominal closed loop of :func:`ramp_lag_samples` driven by a unit step of the
    reference (the preview seeing it ``N`` samples ahead when ``preview``): the step
    response's first difference is the impulse response ``h`` (unit sum); returns
    ``(mean, m2)`` with ``mean = sum t h_t`` (samples; equal to :func:`ramp_lag_samples`) and
    ``m2 = sum (t - mean)^2 h_t`` (samples squared; negative when the response overshoots).
    After a time advance by ``mean``, a reference with constant acceleration ``a`` (per
    sample squared) is tracked with the steady error ``a m2 / 2``: the size of what a lead
    leaves on a curved path.
    """
    A, B, C = axis.At, axis.Bt[:, 0], axis.Ct[0]
    N = len(axis.K_preview)
    Kd = np.asarray(axis.K_preview, float) if preview else np.zeros(N)
    n = A.shape[0]
    k0 = N                                    # reference: 0 before sample N, 1 from it on
    r = np.zeros(n_samples + N + 1)
    r[k0:] = 1.0
    xi = np.zeros(n)
    y = np.zeros(n_samples)
    KN = float(axis.K @ axis.N_xi)
    for k in range(n_samples):
        y[k] = C @ xi
        du = -(axis.K @ xi) + KN * r[k] + Kd @ np.diff(r[k:k + N + 1])
        xi = A @ xi + B * du
    h = np.diff(np.r_[0.0, y])
    t = np.arange(n_samples) - k0
    mass = h.sum()
    mean = float((t * h).sum() / mass)
    return mean, float(((t - mean) ** 2 * h).sum() / mass)
