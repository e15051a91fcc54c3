"""The Fast Gradient Method of Algorithm 1: its offline constants and its solvers.

* :func:`fgm_constants` — the one place the step constants ``1/L`` and
  ``beta = (sqrt(L) - sqrt(mu)) / (sqrt(L) + sqrt(mu))`` are computed;
* :func:`fgm_data` — everything Algorithm 1 precomputes for a Hessian ``H``;
* :func:`fgm_solve` — Algorithm 1 on one QP in plain numpy (the reference, from
  :mod:`afmscan.control._fgm_numpy`);
* :func:`fgm_solve_batch` — many QPs in one call, by the numba kernel
  (:mod:`afmscan.control._fgm_kernel`) or its numpy twin;
* :func:`fgm_solve_axes_batch` — many two-axis QPs, the way the closed loop solves them (the
  unrolled kernel of :mod:`afmscan.control._fgm_unrolled` where the horizon has one).

The closed-loop simulator calls the numba kernel every sample; tests check the kernel
against its twin and both against the exact QP solution.
"""

from __future__ import annotations

import math
import numpy as np

from .._shared.errors import InputError
from .._shared.kernels import BACKENDS, check_backend, kernel_module
from ._fgm_numpy import fgm_solve, shift_warm_start
from .fgm_data import FGMData

__all__ = ["FGMData", "fgm_constants", "fgm_data", "fgm_solve", "fgm_solve_batch", "fgm_solve_axes_batch",
           "shift_warm_start", "BACKENDS"]


def fgm_constants(L, mu):
    """Algorithm 1's step constants from the eigenvalue bounds ``L >= lambda_max(H)``,
    ``0 < mu <= lambda_min(H)``.

    Returns
    -------
    inv_L, beta : float
        ``1 / L`` and the fixed momentum ``(sqrt(L) - sqrt(mu)) / (sqrt(L) + sqrt(mu))``.

    References
    ----------
    Braker & Pao, Algorithm 1 ("Require" line); Jerez et al. (2014).
    """
    L, mu = float(L), float(mu)
    if not (mu > 0 and L >= mu and math.isfinite(L)):
        raise InputError(f"the FGM needs 0 < mu <= L < inf, got L = {L:.3g}, mu = {mu:.3g}")
    return 1.0 / L, (math.sqrt(L) - math.sqrt(mu)) / (math.sqrt(L) + math.sqrt(mu))


def fgm_data(H, L=None, mu=None):
    """Precompute ``I - H/L``, ``1/L`` and ``beta`` for a Hessian ``H``.

    Parameters
    ----------
    H : ndarray (n, n)
        Symmetric positive definite.
    L, mu : float, optional
        Eigenvalue bounds to use instead of ``H``'s own extreme eigenvalues (e.g. those of a
        larger block-diagonal Hessian that ``H`` is one block of).

    Raises
    ------
    InputError
        If ``H`` is not symmetric positive definite.
    """
    H = np.asarray(H, float)
    if H.ndim != 2 or H.shape[0] != H.shape[1] or not np.allclose(H, H.T, rtol=1e-10, atol=0):
        raise InputError("H must be a symmetric square matrix")
    w = np.linalg.eigvalsh(H)
    if w[0] <= 0:
        raise InputError("H must be positive definite for the FGM (smallest eigenvalue "
                         f"{w[0]:.3g})")
    L = float(w[-1]) if L is None else float(L)
    mu = float(w[0]) if mu is None else float(mu)
    inv_L, beta = fgm_constants(L, mu)
    M = np.eye(H.shape[0]) - H * inv_L
    M.setflags(write=False)
    return FGMData(M, inv_L, beta, L, mu)


def fgm_solve_batch(data: FGMData, Q, du_max, U0, J_max=20, tol=0.0, backend="numba"):
    """Solve ``min 1/2 U'HU + q'U  s.t. |U| <= du_max`` for every row ``q`` of ``Q``.

    Parameters
    ----------
    data : FGMData
    Q, U0 : ndarray (n_qp, n)
        Linear terms and initial iterates (projected onto the box first).
    du_max : float
    J_max : int
    tol : float
        Early exit when no move changes by more than ``tol`` (0: exactly ``J_max``).
    backend : {"numba", "numpy"}

    Returns
    -------
    U : ndarray (n_qp, n)
    iterations : ndarray of int (n_qp,)
    """
    fgm_batch = kernel_module(__package__, "fgm", backend).fgm_batch
    return fgm_batch(np.ascontiguousarray(data.M), float(data.inv_L), float(data.beta),
                     np.ascontiguousarray(Q, float), float(du_max), np.ascontiguousarray(U0, float),
                     int(J_max), float(tol))


def fgm_solve_axes_batch(datas, Q, du_max, U0, J_max=20, backend="numba"):
    """Solve two-axis QPs the way the closed loop does: per axis ``a`` and QP ``k``,
    ``min 1/2 U'H_a U + Q[k, a]'U  s.t. |U| <= du_max``, exactly ``J_max`` iterations.

    Parameters
    ----------
    datas : sequence of FGMData
        One per axis (same ``N``).
    Q, U0 : ndarray (n_qp, m, N)
        Linear terms and initial iterates (projected onto the box first).
    du_max : float or sequence of float
        Bound, or one per axis.
    J_max : int
    backend : {"numba", "numpy"}

    Returns
    -------
    U : ndarray (n_qp, m, N)
    """
    check_backend(backend)
    Q = np.ascontiguousarray(Q, float)
    if Q.ndim != 3 or Q.shape[1] != len(datas) or np.shape(U0) != Q.shape:
        raise InputError("Q and U0 must be (n_qp, n_axes, N) with one FGMData per axis")
    M = np.ascontiguousarray(np.stack([d.M for d in datas]))
    invL = np.array([d.inv_L for d in datas])
    beta = np.array([d.beta for d in datas])
    du = np.broadcast_to(np.asarray(du_max, float), (len(datas),)).copy()
    # the numba side is the generated two-axis kernel (_fgm_unrolled), its twin _fgm_numpy
    fgm_pair_batch = kernel_module(__package__, "fgm", backend, kernel="_fgm_unrolled").fgm_pair_batch
    return fgm_pair_batch(M, invL, beta, Q, du, np.ascontiguousarray(U0, float), int(J_max))
