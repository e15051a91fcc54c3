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

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from .._shared.errors import InputError

__all__ = ["modal_realization", "balanced_realization", "zpk_to_balanced_ss", "BlockDiagonalForm",
           "block_diagonal_form"]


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


@dataclass(frozen=True)
class BlockDiagonalForm:
    """A state-space system in real modal coordinates: ``x = T z``.

    Attributes
    ----------
    T, T_inv : ndarray (n, n)
        The change of coordinates and its inverse.
    A : ndarray (n, n)
        ``T^{-1} A T``: one 2 x 2 block per complex pair (states ``2p, 2p + 1`` for
        ``p < n_pairs``), then one 1 x 1 block per real pole; all other entries exactly zero.
        With ``n_pairs = -1`` the form is the original, dense ``A`` (see
        :func:`block_diagonal_form`).
    B, C : ndarray
        ``T^{-1} B`` (n, m) and ``C T`` (p, n).
    n_pairs : int
        Number of 2 x 2 blocks, or -1 for the dense fallback.
    cond_T : float
        Condition number of ``T``.
    """

    T: np.ndarray
    T_inv: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    n_pairs: int
    cond_T: float

    @property
    def modal(self):
        return self.n_pairs >= 0


def block_diagonal_form(A, B, C, max_cond=1e6):
    """Real modal (1 x 1 / 2 x 2 block-diagonal) coordinates of ``(A, B, C)``.

    A simulation step then costs about 2 multiply-adds per state instead of ``n``. Each
    conjugate pair ``lambda = a + ib`` with eigenvector ``v`` contributes the real basis
    ``[Re v, Im v]`` (block ``[[a, b], [-b, a]]``); columns are scaled to unit norm.

    Parameters
    ----------
    A, B, C : ndarray
        Discrete system, shapes (n, n), (n, m), (p, n).
    max_cond : float
        When the eigenvector basis is worse conditioned than this (nearly repeated or
        defective poles), the system is returned unchanged (``T = I``, ``n_pairs = -1``):
        such a basis would cost more accuracy than the structure saves.

    Returns
    -------
    BlockDiagonalForm
    """
    A, B, C = (np.atleast_2d(np.asarray(M_, float)) for M_ in (A, B, C))
    n = A.shape[0]
    w, V = np.linalg.eig(A)
    tol = 1e-12 * max(1.0, float(np.max(np.abs(w)))) if n else 0.0
    pairs = [k for k in range(n) if w[k].imag > tol]
    reals = [k for k in range(n) if abs(w[k].imag) <= tol]
    cols = []
    for k in sorted(pairs, key=lambda k: (-abs(w[k]), w[k].imag)):
        cols += [V[:, k].real, V[:, k].imag]
    for k in sorted(reals, key=lambda k: -w[k].real):
        cols.append(V[:, k].real)
    dense = BlockDiagonalForm(np.eye(n), np.eye(n), A.copy(), B.copy(), C.copy(), -1, 1.0)
    if len(cols) != n:                                   # unpaired complex eigenvalues: numerically defective
        return dense
    T = np.column_stack(cols) if n else np.zeros((0, 0))
    T = T / np.linalg.norm(T, axis=0)
    cond = float(np.linalg.cond(T)) if n else 1.0
    if not np.isfinite(cond) or cond > max_cond:
        return dense
    T_inv = np.linalg.inv(T)
    Am = T_inv @ A @ T
    keep = np.zeros((n, n), bool)
    n_pairs = len(pairs)
    for p in range(n_pairs):
        keep[2 * p:2 * p + 2, 2 * p:2 * p + 2] = True
    keep[np.arange(2 * n_pairs, n), np.arange(2 * n_pairs, n)] = True
    off = np.abs(Am[~keep]).max(initial=0.0)
    if off > 1e-9 * max(1.0, np.abs(A).max()):           # not block diagonal after all: keep the original
        return dense
    Am[~keep] = 0.0
    return BlockDiagonalForm(T, T_inv, Am, T_inv @ B, C @ T, n_pairs, cond)
