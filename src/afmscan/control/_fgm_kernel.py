"""Numba kernels of the FGM (Algorithm 1); the plain-numpy twin is :mod:`afmscan.control._fgm_numpy`.

``fgm_inplace`` is the generic solver (any ``N``, optional early exit); the closed-loop
kernel calls it for horizons without an unrolled two-axis version
(:mod:`afmscan.control._fgm_unrolled`), whose reference is ``fgm_pair_generic``.
``fgm_batch`` solves a sequence of QPs in one compiled call (for benchmarks and for
replaying a logged run).
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["fgm_inplace", "fgm_batch", "fgm_pair_generic", "FASTMATH_FLAGS"]

# Let LLVM reassociate sums (SIMD dot products) and fuse multiply-adds; no assumptions
# about NaN or infinity, so comparisons and clipping keep their IEEE meaning.
FASTMATH_FLAGS = {"reassoc", "contract"}
_FAST = FASTMATH_FLAGS


@nb.njit(cache=True, fastmath=_FAST, inline="always")
def fgm_inplace(Mf, invL, beta, q, du_max, U, J_max, tol, N, v, t, t2, f):
    """Algorithm 1 in place on ``U`` (holding the initial iterate); returns the iterations
    used and whether any bound is active at the solution.

    ``t = (I - H/L) v - f`` is accumulated column by column (an axpy per column, which
    vectorises; ``I - H/L`` is symmetric, so its rows serve as its columns) into two
    accumulators, the first and second half of the columns, so that two independent
    multiply-add chains overlap (about 25 % faster than one). ``v``, ``t``, ``t2``, ``f``
    are scratch of length ``N``.
    """
    h = N // 2
    b1 = 1.0 + beta
    for i in range(N):
        v[i] = U[i]
        f[i] = invL * q[i]                                   # Algorithm 1, line 1
    its = 0
    for j in range(J_max):
        its = j + 1
        for i in range(N):
            t[i] = -f[i]
            t2[i] = 0.0
        for c in range(h):                                   # line 3
            va = v[c]
            vb = v[c + h]
            for i in range(N):
                t[i] += Mf[c, i] * va
                t2[i] += Mf[c + h, i] * vb
        for c in range(2 * h, N):
            vc = v[c]
            for i in range(N):
                t[i] += Mf[c, i] * vc
        if tol > 0.0:
            step = 0.0
            for i in range(N):
                un = min(max(t[i] + t2[i], -du_max), du_max)   # line 4: projection
                step = max(step, abs(un - U[i]))
                v[i] = b1 * un - beta * U[i]                 # line 5: momentum
                U[i] = un
            if step <= tol:
                break
        else:
            for i in range(N):
                un = min(max(t[i] + t2[i], -du_max), du_max)
                v[i] = b1 * un - beta * U[i]
                U[i] = un
    active = False
    for i in range(N):
        if abs(U[i]) >= du_max * (1.0 - 1e-12):
            active = True
    return its, active


@nb.njit(cache=True, fastmath=_FAST)
def fgm_batch(Mf, invL, beta, Q, du_max, U0, J_max, tol):
    """Solve ``len(Q)`` QPs ``1/2 U'HU + q'U`` (``q = Q[i]``) from initial iterates ``U0[i]``.

    Parameters
    ----------
    Mf : ndarray (N, N)
        ``I - H/L``.
    invL, beta : float
    Q, U0 : ndarray (n_qp, N)
    du_max : float
    J_max : int
    tol : float
        Early exit tolerance (0: exactly ``J_max`` iterations).

    Returns
    -------
    U : ndarray (n_qp, N)
    iterations : ndarray (n_qp,)
    """
    n_qp, N = Q.shape
    U = np.empty((n_qp, N))
    its = np.empty(n_qp, np.int64)
    Ui = np.empty(N)
    v = np.empty(N)
    t = np.empty(N)
    t2 = np.empty(N)
    f = np.empty(N)
    for k in range(n_qp):
        for i in range(N):
            u = U0[k, i]
            Ui[i] = du_max if u > du_max else (-du_max if u < -du_max else u)
        its[k], _ = fgm_inplace(Mf, invL, beta, Q[k], du_max, Ui, J_max, tol, N, v, t, t2, f)
        for i in range(N):
            U[k, i] = Ui[i]
    return U, its


@nb.njit(cache=True, fastmath=_FAST)
def fgm_pair_generic(M, invL, beta, q, du, U, J):
    """Algorithm 1 on every axis, ``J`` iterations, in place on ``U`` (m, N) (the reference of
    the unrolled :func:`afmscan.control._fgm_unrolled.fgm_pair`, with its arguments)."""
    m, N = U.shape
    v = np.empty(N)
    t = np.empty(N)
    t2 = np.empty(N)
    f = np.empty(N)
    for a in range(m):
        fgm_inplace(M[a], invL[a], beta[a], q[a], du[a], U[a], J, 0.0, N, v, t, t2, f)
