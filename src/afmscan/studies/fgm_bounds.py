"""Convergence certificates of the FGM (Richter, Jones & Morari 2012) and diagonal preconditioning.

Algorithm 1 is Nesterov's constant step scheme for an ``L``-smooth, ``mu``-strongly convex
objective on a simple set (fixed ``beta = (sqrt L - sqrt mu)/(sqrt L + sqrt mu)``). For it
(Nesterov 2004, Thm. 2.2.3 with ``gamma_0 = mu``; Richter, Jones & Morari, IEEE TAC 57(6),
2012, eq. (10))

    f(U_j) - f*  <=  rate(kappa, j) * ( f(U_0) - f* + mu/2 ||U_0 - U*||^2 ),
    rate(kappa, j) = min{ (1 - 1/sqrt(kappa))^j ,  4 / (2 + j / sqrt(kappa))^2 },

and strong convexity turns it into a bound on the iterate, ``||U_j - U*||^2 <= 2 (f(U_j) - f*) / mu``.

* :func:`richter_error_bound` evaluates it per QP from the exact solution (an *a posteriori*
  certificate: it must lie above the measured error, which the tests check).
* :func:`certified_contraction` is the data-independent form: if the first iteration is a
  plain projected gradient step (momentum restarted after it), the gradient-mapping
  inequality gives ``f(U_1) - f* + mu/2 ||U_1 - U*||^2 <= (L - mu)/2 ||U_0 - U*||^2``, so after
  ``J`` iterations ``||U_J - U*|| <= c(kappa, J) ||U_0 - U*||`` with
  ``c = sqrt((kappa - 1) rate(kappa, J - 1))``. With ``||U_0 - U*||`` at most the box
  diameter ``2 du_max sqrt(n)`` this certifies any start in the box.
  :func:`certified_iterations` inverts it.

Preconditioning. The FGM's projection stays a clip only if the change of variables maps
the box onto a box: ``U = D W`` with ``D`` diagonal (bounds become ``du_max / D_i``). Then
``H -> D H D``, ``Phi -> D Phi``. :func:`precondition` offers Jacobi, Ruiz equilibration,
a per-axis scalar (``groups``) and the *optimal* diagonal (Richter et al. 2012, Sec. VI):

    maximise tau  s.t.  tau H <= E <= H,  E diagonal,   D = E^{-1/2},   kappa(DHD) = 1/tau,

an SDP (cvxpy, Clarabel). ``D = I`` is feasible, so it never raises kappa.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from decimal import Decimal, ROUND_CEILING
from .._shared.validate import check_choice

__all__ = ["fgm_rate", "richter_error_bound", "certified_contraction", "certified_iterations",
           "certified_iterations_for_error", "certified_kappa", "KAPPA_DIGITS",
           "PreconditionResult", "precondition", "PRECONDITIONERS", "condition_number"]

PRECONDITIONERS = ("none", "jacobi", "ruiz", "axis", "sdp")


def condition_number(H):
    """``lambda_max / lambda_min`` of a symmetric positive definite matrix."""
    w = np.linalg.eigvalsh(0.5 * (np.asarray(H, float) + np.asarray(H, float).T))
    if w[0] <= 0:
        raise InputError("H must be positive definite")
    return float(w[-1] / w[0])


def fgm_rate(kappa, j):
    """Richter et al.'s convergence factor ``min{(1 - 1/sqrt k)^j, 4/(2 + j/sqrt k)^2}``."""
    kappa = float(kappa)
    if not kappa >= 1:
        raise InputError("kappa must be at least 1")
    j = np.asarray(j, float)
    s = math.sqrt(kappa)
    geo = np.exp(j * np.log1p(-1.0 / s)) if kappa > 1 else np.zeros_like(j)
    return np.minimum(geo, 4.0 / (2.0 + j / s) ** 2)


def _objective(H, q, U):
    return 0.5 * np.einsum("...i,ij,...j->...", U, H, U) + np.sum(U * q, axis=-1)


def richter_error_bound(H, q, U0, U_star, J, L=None, mu=None):
    """A posteriori bound on ``||U_j - U*||_2`` for ``j = 0..J`` (Algorithm 1 from ``U0``).

    Parameters
    ----------
    H : ndarray (n, n)
    q : ndarray (n,) or (K, n)
        Linear terms (one per QP).
    U0, U_star : ndarray like ``q``
        Initial iterates (in the box) and exact solutions.
    J : int
    L, mu : float, optional
        The constants Algorithm 1 runs with (default: extreme eigenvalues of ``H``).

    Returns
    -------
    ndarray (J + 1,) or (K, J + 1)
    """
    w = np.linalg.eigvalsh(H)
    L = float(w[-1]) if L is None else float(L)
    mu = float(w[0]) if mu is None else float(mu)
    q, U0, U_star = (np.asarray(a, float) for a in (q, U0, U_star))
    gap = _objective(H, q, U0) - _objective(H, q, U_star)
    c0 = np.maximum(gap, 0.0) + 0.5 * mu * np.sum((U0 - U_star) ** 2, axis=-1)
    rate = fgm_rate(L / mu, np.arange(J + 1))
    return np.sqrt(2.0 / mu * np.multiply.outer(c0, rate))


def certified_contraction(kappa, J):
    """``c`` with ``||U_J - U*|| <= c ||U_0 - U*||`` for any start (first iteration a plain
    projected gradient step; see module docstring). ``J >= 1``."""
    J = np.asarray(J, float)
    if np.any(J < 1):
        raise InputError("the certificate needs at least one iteration")
    return np.sqrt((float(kappa) - 1.0) * fgm_rate(kappa, J - 1))


#: Significant digits kept of kappa (rounded up) before an iteration count is derived from it.
KAPPA_DIGITS = 3


def certified_kappa(kappa, digits=KAPPA_DIGITS):
    """``kappa`` rounded *up* to ``digits`` significant digits (exactly, in decimal).

    The certificate is increasing in kappa, so one for the rounded value holds for the true
    one; and an integer derived from it (:func:`certified_iterations`) cannot flip with the
    last bits of a computed kappa, which differ from one CPU to another (the paper-contrast
    tuning's kappa 5892.2 gave J 1714 on one machine and 1715 on another before this rule).
    Only a kappa within its last bits of a ``digits``-digit boundary could still flip.

    Examples
    --------
    >>> certified_kappa(5892.2188), certified_kappa(30.0)
    (5900.0, 30.0)
    """
    d = Decimal(float(kappa))
    if not d.is_finite() or d <= 0:
        raise InputError(f"kappa must be a positive finite number, got {kappa!r}")
    step = Decimal(1).scaleb(d.adjusted() - int(digits) + 1)
    return float(d.quantize(step, rounding=ROUND_CEILING))


def certified_iterations(kappa, eps, j_max=10 ** 7):
    """Smallest ``J`` with ``certified_contraction(certified_kappa(kappa), J) <= eps`` (``None``
    above ``j_max``): kappa is first rounded up to :data:`KAPPA_DIGITS` significant digits
    (:func:`certified_kappa`), so the count is the same on every machine."""
    if not 0 < eps:
        raise InputError("eps must be positive")
    kappa = certified_kappa(kappa)
    if kappa <= 1 + 1e-15:
        return 1
    s = math.sqrt(kappa)
    # geometric branch: (kappa-1) (1-1/s)^(J-1) <= eps^2
    Jg = 1 + math.log(eps ** 2 / (kappa - 1)) / math.log1p(-1.0 / s)
    # sublinear branch: (kappa-1) 4/(2+(J-1)/s)^2 <= eps^2
    Js = 1 + s * (2.0 * math.sqrt(kappa - 1) / eps - 2.0)
    J = max(1, math.ceil(min(Jg, Js) - 1e-9))
    while J > 1 and certified_contraction(kappa, J - 1) <= eps:
        J -= 1
    while certified_contraction(kappa, J) > eps:
        J += 1
        if J > j_max:
            return None
    return int(J)


def certified_iterations_for_error(kappa, n_variables, error=1e-2):
    """Iterations that certify a relative solution error ``||U_J - U*|| / max(||U*||, du_max) <= error``
    from any start in the box (the accuracy measure of :mod:`afmscan.sim.qp_accuracy`).

    Both ``U_0`` and ``U*`` lie in the box, so ``||U_0 - U*|| <= 2 du_max sqrt(n)``, and a
    contraction ``eps = error / (2 sqrt(n))`` suffices (:func:`certified_iterations`).

    Parameters
    ----------
    kappa : float
        Condition number of the (MIMO) Hessian.
    n_variables : int
        Size of the QP (``N m``).
    error : float

    Returns
    -------
    int or None
    """
    if int(n_variables) < 1 or not error > 0:
        raise InputError("need n_variables >= 1 and error > 0")
    return certified_iterations(kappa, float(error) / (2.0 * math.sqrt(int(n_variables))))


@dataclass(frozen=True)
class PreconditionResult:
    """A diagonal change of variables ``U = D W`` for the box QP.

    Attributes
    ----------
    method : str
    D : ndarray (n,)
    kappa_before, kappa_after : float
    H : ndarray
        ``D H D``.
    """

    method: str
    D: np.ndarray
    kappa_before: float
    kappa_after: float
    H: np.ndarray

    def transform(self, Phi, du_max):
        """``D Phi`` and the per-variable bounds ``du_max / D`` of the scaled QP."""
        return self.D[:, None] * np.asarray(Phi, float), float(du_max) / self.D

    def summary(self):
        return {"method": self.method, "kappa_before": self.kappa_before, "kappa_after": self.kappa_after,
                "reduction": self.kappa_before / self.kappa_after,
                "D_min": float(self.D.min()), "D_max": float(self.D.max())}


def _ruiz(H, iters=50):
    d = np.ones(H.shape[0])
    for _ in range(iters):
        Hs = H * np.outer(d, d)
        r = 1.0 / np.sqrt(np.max(np.abs(Hs), axis=1))
        d *= r
        if np.max(np.abs(r - 1)) < 1e-10:
            break
    return d


def _sdp_diagonal(H, solver="CLARABEL"):
    import cvxpy as cp  # cvxpy: ~1 s of import, only for the SDP bound

    n = H.shape[0]
    s = 1.0 / np.sqrt(np.diag(H))          # Jacobi first, for the solver's numerics
    Hs = H * np.outer(s, s)
    Hs = 0.5 * (Hs + Hs.T)
    e = cp.Variable(n)
    tau = cp.Variable()
    cons = [Hs - cp.diag(e) >> 0, cp.diag(e) - tau * Hs >> 0, e >= 0]
    prob = cp.Problem(cp.Maximize(tau), cons)
    for sv in dict.fromkeys([solver, "CLARABEL", "SCS"]):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=sv)
        except (cp.error.SolverError, ArithmeticError, ValueError):
            continue
        if prob.status in ("optimal", "optimal_inaccurate") and e.value is not None:
            break
    else:
        return np.ones(n)
    E = np.maximum(np.asarray(e.value), 1e-300)
    return s / np.sqrt(E)


def precondition(H, method="sdp", groups=None):
    """Diagonal preconditioner of ``H`` (see module docstring).

    Parameters
    ----------
    H : ndarray (n, n)
    method : {"none", "jacobi", "ruiz", "axis", "sdp"}
        ``"axis"`` scales each group of variables (``groups``: list of index arrays, e.g.
        the variables of each stage axis) by one scalar so that the groups' largest
        eigenvalues agree; ``"sdp"`` is the optimal diagonal (never worse than ``D = I``).
        Jacobi and Ruiz can *raise* kappa; the result says so (``kappa_after``).

    Returns
    -------
    PreconditionResult
    """
    H = 0.5 * (np.asarray(H, float) + np.asarray(H, float).T)
    n = H.shape[0]
    k0 = condition_number(H)
    check_choice("preconditioner", method, PRECONDITIONERS)
    if method == "none":
        D = np.ones(n)
    elif method == "jacobi":
        D = 1.0 / np.sqrt(np.diag(H))
    elif method == "ruiz":
        D = _ruiz(H)
    elif method == "axis":
        if not groups:
            raise InputError("the 'axis' preconditioner needs the variable groups")
        D = np.ones(n)
        for g in groups:
            g = np.asarray(g)
            D[g] = 1.0 / np.sqrt(np.linalg.eigvalsh(H[np.ix_(g, g)])[-1])
    else:
        D = _sdp_diagonal(H)
    D = D / np.exp(np.mean(np.log(D)))       # the scale of D is free; centre it on 1
    Hp = H * np.outer(D, D)
    k1 = condition_number(Hp)
    if method == "sdp" and k1 > k0:            # solver tolerance: D = I is feasible
        return PreconditionResult(method, np.ones(n), k0, k0, H)
    return PreconditionResult(method, D, k0, k1, Hp)
