"""Well-conditioned state-space realisations of SISO discrete transfer functions.

A controllable-canonical realisation of a lightly damped 12th-order piezo axis has
states that differ by many orders of magnitude (the condensed MPC Hessian built on it
had a condition number near 1e10). We therefore realise through the modal
(partial-fraction) form, which never forms the polynomial coefficients, and then
balance it so that every state carries comparable energy.

python-control's ``balred``/``balance`` need slycot, which is not installable
everywhere; the square-root balancing below is a few lines of scipy and has no such
dependency.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from .._shared.errors import InputError

__all__ = ["modal_realization", "balanced_realization", "zpk_to_balanced_ss"]


def _pair_conjugates(poles, tol=1e-9):
    """Return real poles and one representative (positive imag) of each conjugate pair."""
    poles = np.asarray(poles, dtype=complex)
    real = [p.real for p in poles if abs(p.imag) <= tol * max(1.0, abs(p))]
    cplx = [p for p in poles if p.imag > tol * max(1.0, abs(p))]
    n_neg = sum(1 for p in poles if p.imag < -tol * max(1.0, abs(p)))
    if n_neg != len(cplx):
        raise InputError("complex poles must come in conjugate pairs")
    return np.array(real), np.array(cplx)


def modal_realization(zeros, poles, gain):
    """Real modal realisation (A, B, C) of a strictly proper SISO transfer function.

    Parameters
    ----------
    zeros, poles : array_like of complex
        Zeros and poles in the z-plane (conjugate pairs complete). The poles must be
        distinct and more numerous than the zeros.
    gain : float
        Gain k of ``G(z) = k * prod(z - z_i) / prod(z - p_i)``.

    Returns
    -------
    A, B, C : ndarray
        Real matrices with one 1x1 block per real pole and one 2x2 block per conjugate
        pair, ``G(z) = C (zI - A)^{-1} B``.
    """
    zeros = np.asarray(zeros, dtype=complex)
    poles = np.asarray(poles, dtype=complex)
    if len(zeros) >= len(poles):
        raise InputError("the transfer function must be strictly proper")
    if len(np.unique(np.round(poles, 12))) != len(poles):
        raise InputError("poles must be distinct for a modal realisation")

    def residue(p):
        others = poles[np.abs(poles - p) > 0]
        return gain * np.prod(p - zeros) / np.prod(p - others)

    real, cplx = _pair_conjugates(poles)
    n = len(poles)
    A = np.zeros((n, n))
    B = np.zeros(n)
    C = np.zeros(n)
    i = 0
    for p in real:
        r = residue(complex(p, 0.0)).real
        A[i, i] = p
        # split the residue evenly between B and C to keep the state scale moderate
        B[i] = np.sqrt(abs(r))
        C[i] = np.sign(r) * np.sqrt(abs(r))
        i += 1
    for p in cplx:
        r = residue(p)
        a, b = p.real, p.imag
        # r/(z-p) + conj(r)/(z-conj(p)) = (2 Re(r) z - 2 Re(r conj(p))) / ((z-a)^2 + b^2)
        A[i:i + 2, i:i + 2] = [[a, b], [-b, a]]
        B[i:i + 2] = [0.0, 1.0]
        # C (zI - A)^{-1} [0, 1]^T = (c0 b + c1 (z - a)) / ((z-a)^2 + b^2)
        c1 = 2.0 * r.real
        c0 = (-2.0 * (r * np.conj(p)).real - c1 * (-a)) / b
        C[i:i + 2] = [c0, c1]
        i += 2
    return A, B.reshape(-1, 1), C.reshape(1, -1)


def _psd_sqrt_factor(W):
    """Return L with L L^T = W for a symmetric positive (semi)definite W."""
    W = 0.5 * (W + W.T)
    try:
        return linalg.cholesky(W, lower=True)
    except linalg.LinAlgError:
        w, V = linalg.eigh(W)
        return V * np.sqrt(np.clip(w, 0.0, None))


def balanced_realization(A, B, C):
    """Square-root balanced realisation of a stable discrete system.

    Parameters
    ----------
    A, B, C : array_like
        A stable discrete-time realisation.

    Returns
    -------
    Ab, Bb, Cb : ndarray
        The balanced realisation (equal, diagonal controllability and observability
        gramians).
    hsv : ndarray
        Hankel singular values, largest first.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    C = np.asarray(C, float)
    if np.max(np.abs(linalg.eigvals(A))) >= 1.0:
        raise InputError("balanced realisation needs a stable system (all |poles| < 1)")
    Wc = linalg.solve_discrete_lyapunov(A, B @ B.T)
    Wo = linalg.solve_discrete_lyapunov(A.T, C.T @ C)
    Lc = _psd_sqrt_factor(Wc)
    Lo = _psd_sqrt_factor(Wo)
    U, s, Vt = linalg.svd(Lo.T @ Lc)
    if np.any(s <= 0):
        raise InputError("system is not minimal: a Hankel singular value is zero")
    s_isqrt = 1.0 / np.sqrt(s)
    T = Lc @ Vt.T * s_isqrt          # x = T xb
    Ti = (s_isqrt[:, None] * U.T) @ Lo.T
    Ab = Ti @ A @ T
    Bb = Ti @ B
    Cb = C @ T
    # fix the sign of each state so that B is non-negative: a reproducible realisation
    sign = np.where(Bb[:, 0] < 0, -1.0, 1.0)
    Ab = sign[:, None] * Ab * sign[None, :]
    Bb = sign[:, None] * Bb
    Cb = Cb * sign[None, :]
    return Ab, Bb, Cb, s


def zpk_to_balanced_ss(zeros, poles, gain):
    """Balanced (A, B, C) of a strictly proper discrete SISO zero-pole-gain model.

    See :func:`modal_realization` and :func:`balanced_realization`.
    """
    A, B, C = modal_realization(zeros, poles, gain)
    Ab, Bb, Cb, _ = balanced_realization(A, B, C)
    return Ab, Bb, Cb
