"""Inverse optimal control: the state weight Q of the paper's Section V-1 and eq. (8).

The paper does not pick ``Q = gamma C'C`` (that invites pole-zero cancellation of the lightly
damped, imperfectly known modes). Instead it designs a feedback gain ``K_i`` per axis that
damps the resonances, raises the frequency of the dominant modes and cancels the low
frequency real pole/zero pair, then asks for weights that make ``K_i`` LQR-optimal with
``R_i = 1``: find ``Q_i = Q_i' >= 0``, ``P = P' >= 0``, ``P_1 = P_1' > 0`` with

    0 = (A - B K)' P (A - B K) - P + K' R K + Q           (closed-loop Lyapunov / Bellman)
    0 = B' P A - (R + B' P B) K                            (K is the LQR gain of P)
    Q > A' P_1 A - P_1                                      (detectability certificate)

(the paper prints ``- K'RK``; the cost of ``u = -Kx`` is ``x'(Q + K'RK)x``, so the sign is +).

``P`` is a linear function of ``Q`` for a stabilising ``K`` (first equation), so we
eliminate it exactly (Kronecker form) and solve a small SDP in ``Q`` and ``P_1`` with
cvxpy (Clarabel, SCS as fallback), minimising ``trace(Q)``: of all weights that make ``K``
optimal, the smallest, which keeps the condensed Hessian best conditioned. Not every gain
is LQR-optimal for some ``Q >= 0`` (the return-difference condition), so the problem can be
infeasible: :func:`inverse_optimal_weights` then reports ``feasible = False`` and
:func:`require_feasible` raises a ``ValueError`` naming the axis.

The MPC weight of eq. (8) puts ``Q_i`` on each axis' own states and zero on its delay
register and input state (:func:`mpc_state_weight`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from .._shared.cache import source_digest
from .._shared.errors import InputError

__all__ = ["PoleTargets", "InverseOptimalResult", "invariant_zeros", "target_poles", "place_gain",
           "inverse_optimal_weights", "lqr_gain", "design_axis", "inverse_optimal_design",
           "require_feasible", "mpc_state_weight", "modes_Hz", "check_weights", "POLE_TOL", "GAIN_TOL",
           "sdp_code_digest"]


@dataclass(frozen=True)
class PoleTargets:
    """How the target closed-loop poles of each axis are obtained from its open-loop poles.

    Attributes
    ----------
    zeta : float
        Complex pole pairs with less damping get this damping (the resonances are damped).
    freq_scale : float
        Natural frequency of the dominant modes (below ``dominant_Hz``) is multiplied by it.
    dominant_Hz : float
        Modes below this frequency count as dominant.
    cancel_below_Hz : float
        A real pole below this frequency is moved onto the nearest real zero (the low
        frequency pole/zero pair of Fig. 1 then cancels).
    """

    zeta: float = 0.7
    freq_scale: float = 1.5
    dominant_Hz: float = 400.0
    cancel_below_Hz: float = 100.0

    def __post_init__(self):
        if not 0 < self.zeta < 1:
            raise InputError("target damping zeta must be in (0, 1)")
        if not self.freq_scale > 0:
            raise InputError("freq_scale must be positive")
        if self.dominant_Hz < 0 or self.cancel_below_Hz < 0:
            raise InputError("dominant_Hz and cancel_below_Hz must not be negative")


@dataclass(frozen=True)
class InverseOptimalResult:
    """Outcome of the inverse optimal control problem for one axis.

    Attributes
    ----------
    name : str
    feasible : bool
        Whether a ``Q >= 0`` making ``K`` LQR-optimal was found (and checked).
    status : str
        Solver status, or the reason for infeasibility.
    K : ndarray (1, n)
        Target gain.
    Q, P, P1 : ndarray (n, n) or None
        Weights and certificates (``Q`` projected onto the PSD cone).
    K_lqr : ndarray (1, n) or None
        LQR gain of ``(A, B, Q, R)`` from the Riccati equation: reproduces ``K``.
    gain_rel_error : float or None
        ``||K_lqr - K|| / ||K||``.
    residual : dict
        Relative residuals of the two equations and the smallest eigenvalues of the LMIs.
    target_poles, closed_loop_poles : ndarray
    solver : str
    """

    name: str
    feasible: bool
    status: str
    K: np.ndarray
    Q: np.ndarray | None
    P: np.ndarray | None
    P1: np.ndarray | None
    K_lqr: np.ndarray | None
    gain_rel_error: float | None
    residual: dict = field(default_factory=dict)
    target_poles: np.ndarray | None = None
    closed_loop_poles: np.ndarray | None = None
    solver: str = ""
    R: float = 1.0

    def summary(self, Ts_s=None):
        """JSON-friendly facts (no matrices but ``K``)."""
        out = {"axis": self.name, "feasible": bool(self.feasible), "status": self.status,
               "solver": self.solver, "R": self.R, "K": np.asarray(self.K).ravel().tolist(),
               "gain_rel_error": self.gain_rel_error, "residual": self.residual}
        if self.Q is not None:
            w = np.linalg.eigvalsh(self.Q)
            out.update(trace_Q=float(np.trace(self.Q)), max_eig_Q=float(w[-1]),
                       rank_Q=int(np.sum(w > 1e-9 * max(w[-1], 1e-300))))
        if Ts_s and self.closed_loop_poles is not None:
            out["closed_loop_modes"] = [{"frequency_Hz": f, "zeta": z}
                                        for f, z in modes_Hz(self.closed_loop_poles, Ts_s)]
        return out


def modes_Hz(poles, Ts_s):
    """``(frequency_Hz, zeta)`` of discrete poles (one entry per real pole / conjugate pair)."""
    out = []
    for p in np.asarray(poles, complex):
        if p.imag < -1e-12 or p == 0:
            continue
        s = np.log(p) / Ts_s
        wn = abs(s)
        out.append((float(wn / (2 * np.pi)), float(-s.real / wn) if wn > 0 else 1.0))
    return sorted(out)


def invariant_zeros(A, B, C):
    """Finite invariant zeros of a SISO ``(A, B, C, 0)`` (generalised eigenvalues of the pencil)."""
    n = A.shape[0]
    M = np.block([[A, B], [C, np.zeros((C.shape[0], B.shape[1]))]])
    E = linalg.block_diag(np.eye(n), np.zeros((C.shape[0], B.shape[1])))
    w = linalg.eigvals(M, E)
    return w[np.isfinite(w) & (np.abs(w) < 1e6)]


def _pair(wn, zeta, sign):
    return -zeta * wn + 1j * sign * wn * np.sqrt(1 - zeta ** 2)


def target_poles(axis, targets: PoleTargets | None = None):
    """Target closed-loop poles of one axis (delay-free part) from its open-loop poles.

    Complex pairs damped below ``targets.zeta`` get that damping; dominant modes (below
    ``dominant_Hz``) have their frequency multiplied by ``freq_scale``; a real pole below
    ``cancel_below_Hz`` is moved onto the nearest positive real zero (cancellation of the
    low-frequency pole/zero pair).
    """
    t = targets or PoleTargets()
    Ts = axis.Ts_s
    A, B, C = np.asarray(axis.A), np.asarray(axis.B), np.asarray(axis.C)
    zeros = invariant_zeros(A, B, C)
    real_zeros = zeros[(np.abs(zeros.imag) < 1e-9) & (zeros.real > 0) & (zeros.real < 1)].real
    out = []
    for p in np.linalg.eigvals(A):
        s = np.log(complex(p)) / Ts
        wn = abs(s)
        f = wn / (2 * np.pi)
        if abs(p.imag) < 1e-9:
            if f < t.cancel_below_Hz and real_zeros.size:
                out.append(complex(real_zeros[np.argmin(np.abs(real_zeros - p.real))]))
                continue
            if f < t.dominant_Hz:
                wn *= t.freq_scale
            out.append(complex(np.exp(-wn * Ts)))
            continue
        zeta = -s.real / wn
        if f < t.dominant_Hz:
            wn *= t.freq_scale
        zeta = max(zeta, t.zeta)
        out.append(complex(np.exp(_pair(wn, zeta, np.sign(s.imag)) * Ts)))
    return np.array(out)


def place_gain(A, B, poles):
    """State-feedback gain ``K`` (1 x n) with ``eig(A - B K) = poles`` (scipy's place_poles)."""
    from scipy import signal          # imported here: scipy.signal costs ~0.5 s of import

    try:
        res = signal.place_poles(np.asarray(A, float), np.asarray(B, float), poles)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise InputError(f"pole placement failed: {exc}") from None
    return np.asarray(res.gain_matrix)


def lqr_gain(A, B, Q, R=1.0):
    """Discrete LQR gain ``K = (R + B'PB)^{-1} B'PA`` with ``P`` from the Riccati equation."""
    Rm = np.atleast_2d(float(R)) if np.ndim(R) == 0 else np.asarray(R, float)
    P = linalg.solve_discrete_are(A, B, 0.5 * (Q + Q.T), Rm)
    return np.linalg.solve(Rm + B.T @ P @ B, B.T @ P @ A), 0.5 * (P + P.T)


#: Singular values of the optimality equations below this fraction of the largest count as zero
#: (their null space is where the SDP searches; float64 with ~1e3 growth).
_NULLSPACE_RTOL = 1e-13


#: A stored gain still "places the target poles" of an axis when every closed-loop pole lies within
#: this distance (z-plane) of a target and every target within it of a pole. The poles of these
#: lightly damped balanced models move ~1e4 times a relative change of the arrays (measured on
#: the NPXY100A: 1e-12 -> 1e-8, 1e-9 -> 1e-5), and place_poles itself reaches ~1e-10; so 1e-6
#: accepts the last-bit differences between CPUs (~1e-15) with a margin of 1e5 and rejects a model
#: changed by 1e-8 or more.
POLE_TOL = 1e-6

#: A stored ``Q`` still "makes the gain LQR-optimal" when the Riccati gain of ``(A, B, Q, R)`` is
#: within this relative distance of it: the SDP's own answer reaches 4e-6 (y axis, Clarabel at its
#: default 1e-8 tolerances, the PSD projection dominating), and the design accepts up to
#: ``gain_tol`` = 1e-3.
GAIN_TOL = 1e-4


def sdp_code_digest():
    """Digest of this module's source: a portable key part of every weight it computes (text,
    the same on every machine; any change of the SDPs or the pole targets changes it)."""
    return source_digest(__file__)


def check_weights(axis, Q, K, targets: PoleTargets | None = None, R=1.0):
    """Whether ``Q`` is a valid inverse-optimal weight of ``axis`` for the stored gain ``K``.

    What a fresh :func:`design_axis` would establish, checked without solving an SDP (and
    without scipy.signal: ~0.4 s of import): ``K`` places this model's target poles
    (:func:`target_poles`, within :data:`POLE_TOL`), ``Q`` is symmetric positive semidefinite,
    and the LQR gain of ``(A, B, Q, R)`` is ``K`` (within :data:`GAIN_TOL`). A shipped or cached
    weight is accepted because it passes this check for the model in hand, never because the
    last bits of the model's arrays hash to a stored key.

    Returns
    -------
    (bool, dict)
        The verdict and the measured figures (``pole_error``, ``gain_rel_error``, ``min_eig_rel``).
    """
    A, B = np.asarray(axis.A, float), np.asarray(axis.B, float)
    n = A.shape[0]
    Q = np.asarray(Q, float)
    K = np.atleast_2d(np.asarray(K, float))
    facts = {"pole_error": None, "gain_rel_error": None, "min_eig_rel": None}
    if Q.shape != (n, n) or K.shape != (1, n) or not (np.all(np.isfinite(Q)) and np.all(np.isfinite(K))):
        return False, facts
    if np.linalg.norm(Q - Q.T) > 1e-12 * max(np.linalg.norm(Q), 1e-300):
        return False, facts
    cl = np.linalg.eigvals(A - B @ K)
    tp = target_poles(axis, targets)
    D = np.abs(cl[:, None] - tp[None, :])
    facts["pole_error"] = float(max(D.min(axis=0).max(), D.min(axis=1).max()))
    w = np.linalg.eigvalsh(Q)
    facts["min_eig_rel"] = float(w[0] / max(w[-1], 1e-300))
    try:
        K_lqr, _ = lqr_gain(A, B, Q, R)
    except (linalg.LinAlgError, ValueError, np.linalg.LinAlgError):
        return False, facts
    facts["gain_rel_error"] = float(np.linalg.norm(K_lqr - K) / np.linalg.norm(K))
    ok = (facts["pole_error"] <= POLE_TOL and facts["gain_rel_error"] <= GAIN_TOL
          and facts["min_eig_rel"] >= -1e-9)
    return ok, facts


def _sym_basis(n):
    """Basis of symmetric n x n matrices: (n(n+1)/2, n, n)."""
    E = []
    for i in range(n):
        for j in range(i, n):
            M = np.zeros((n, n))
            M[i, j] = M[j, i] = 1.0
            E.append(M)
    return np.array(E)


def inverse_optimal_weights(A, B, K, R=1.0, name="", solver="CLARABEL", eps=1e-6,
                            gain_tol=1e-3):
    """Solve the inverse LQR problem of the paper's Section V-1 for one axis.

    Parameters
    ----------
    A, B : ndarray
        Delay-free axis model (n, n), (n, 1).
    K : ndarray (1, n)
        Target gain (``u = -K x``); must be stabilising.
    R : float
        Input weight (the paper fixes 1).
    solver : {"CLARABEL", "SCS"}
        First SDP solver to try; the other is the fallback.
    eps : float
        Margin of the strict LMI ``Q - (A'P1A - P1) >= eps I`` (with ``P1 >= I``).
    gain_tol : float
        Largest accepted ``||K_lqr - K|| / ||K||`` of the check by the Riccati equation.

    Returns
    -------
    InverseOptimalResult
        ``feasible`` False (with the reason in ``status``) when no weight exists.
    """
    import cvxpy as cp  # cvxpy: ~1 s of import, only for the inverse-optimal SDP

    A = np.asarray(A, float)
    B = np.asarray(B, float)
    K = np.atleast_2d(np.asarray(K, float))
    n = A.shape[0]
    Rf = float(R)
    Acl = A - B @ K
    cl = np.linalg.eigvals(Acl)
    base = dict(name=name, K=K, Q=None, P=None, P1=None, K_lqr=None, gain_rel_error=None,
                closed_loop_poles=cl, R=Rf)
    if not np.max(np.abs(cl)) < 1:
        return InverseOptimalResult(feasible=False, status="K is not stabilising", **base)
    # P = sum_k Acl'^k (Q + K'RK) Acl^k is linear in Q: P = P_K + sum_b q_b P_b.
    basis = _sym_basis(n)
    lyap = lambda X: linalg.solve_discrete_lyapunov(Acl.T, X)  # noqa: E731  (X = Acl' X Acl + rhs)
    P_K = lyap(Rf * K.T @ K)
    P_b = np.array([lyap(E) for E in basis])
    # optimality: B'PA - (R + B'PB) K = 0  ->  G(P) = B'P A - B'P B K = B'P Acl = R K
    G_K = (B.T @ P_K @ Acl)[0]
    G_b = np.array([(B.T @ Pb @ Acl)[0] for Pb in P_b])         # (n_basis, n)
    # The n optimality equations G_b' q = R K - G_K are solved exactly here, not by the SDP
    # solver: q = q0 + N z over the null space N of G_b'. Posed as equality constraints (as
    # before) their columns spanned ~10 decades and Clarabel stopped on the y axis at once
    # ("InsufficientProgress") on some CPUs, leaving SCS's inaccurate answer; in this form the
    # optimality residual is ~4e-12 relative (measured on both axes) and Clarabel converges.
    rhs = Rf * K[0] - G_K
    q0 = np.linalg.lstsq(G_b.T, rhs, rcond=None)[0]
    _, sv, Vt = np.linalg.svd(G_b.T)
    rank = int(np.sum(sv > sv[0] * _NULLSPACE_RTOL))
    if np.linalg.norm(G_b.T @ q0 - rhs) > 1e-8 * max(np.linalg.norm(rhs), 1e-300):
        return InverseOptimalResult(feasible=False, status="the optimality equations have no solution",
                                    **base)
    N = Vt[rank:].T                                             # orthonormal null space of G_b'
    q_scale = max(float(np.linalg.norm(q0)), 1.0)              # the SDP sees Q / q_scale: O(1) data
    z = cp.Variable(N.shape[1])
    q = q0 / q_scale + N @ z
    Q = sum(q[b] * basis[b] for b in range(len(basis)))
    cons = [Q >> 0]
    # Detectability LMI. For a Schur-stable A the explicit P1 = dlyap(A', I) (>= I, with
    # A'P1A - P1 = -I) satisfies it for every Q >= 0, so it only enters the SDP otherwise
    # (there in the SDP's scale: P1 / q_scale).
    stable_A = bool(np.max(np.abs(np.linalg.eigvals(A))) < 1)
    if stable_A:
        P1 = None
        P1_fixed = linalg.solve_discrete_lyapunov(A.T, np.eye(n))
    else:
        P1 = cp.Variable((n, n), symmetric=True)
        cons += [P1 >> np.eye(n) / q_scale, Q - (A.T @ P1 @ A - P1) >> (eps / q_scale) * np.eye(n)]
    prob = cp.Problem(cp.Minimize(cp.trace(Q)), cons)
    status, used = "not solved", ""
    for s in dict.fromkeys([solver.upper(), "CLARABEL", "SCS"]):
        try:
            kw = {"eps": 1e-8, "max_iters": 50000} if s == "SCS" else {}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=s, **kw)
            status, used = prob.status, s
        except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
            status, used = f"solver error: {str(exc).splitlines()[0]}", s
            continue
        if status in ("optimal", "optimal_inaccurate"):
            break
    if status not in ("optimal", "optimal_inaccurate") or z.value is None:
        return InverseOptimalResult(feasible=False, status=f"no solution ({status})", solver=used, **base)
    q_value = q0 + q_scale * (N @ z.value)
    Qv = np.tensordot(q_value, basis, axes=1)
    w, V = np.linalg.eigh(0.5 * (Qv + Qv.T))
    Qpsd = (V * np.maximum(w, 0.0)) @ V.T
    P = P_K + np.tensordot(q_value, P_b, axes=1)
    P1v = P1_fixed if P1 is None else q_scale * 0.5 * (P1.value + P1.value.T)
    try:
        K_lqr, _ = lqr_gain(A, B, Qpsd, Rf)
        err = float(np.linalg.norm(K_lqr - K) / np.linalg.norm(K))
    except (linalg.LinAlgError, ValueError, np.linalg.LinAlgError):
        K_lqr, err = None, None
    bell = Acl.T @ P @ Acl - P + Rf * K.T @ K + Qpsd
    opt = B.T @ P @ A - (Rf + B.T @ P @ B) * K
    residual = {"lyapunov_rel": float(np.linalg.norm(bell) / max(np.linalg.norm(P), 1e-300)),
                "optimality_rel": float(np.linalg.norm(opt) / max(np.linalg.norm(Rf * K), 1e-300)),
                "min_eig_Q_raw": float(w[0]), "min_eig_P": float(np.linalg.eigvalsh(P)[0]),
                "min_eig_detectability": float(np.linalg.eigvalsh(Qpsd - (A.T @ P1v @ A - P1v))[0])}
    ok = err is not None and err <= gain_tol
    st = status if ok else (f"{status}, but the Riccati check gives ||K_lqr - K||/||K|| = "
                            + ("failed" if err is None else f"{err:.2e}") + f" > {gain_tol:g}")
    return InverseOptimalResult(name=name, feasible=bool(ok), status=st, K=K, Q=Qpsd, P=P, P1=P1v,
                                K_lqr=K_lqr, gain_rel_error=err, residual=residual,
                                closed_loop_poles=cl, solver=used, R=Rf)


def design_axis(axis, targets: PoleTargets | None = None, R=1.0, solver="CLARABEL"):
    """Target poles, the gain that places them, and the inverse-optimal weight of one axis."""
    poles = target_poles(axis, targets)
    K = place_gain(axis.A, axis.B, poles)
    res = inverse_optimal_weights(axis.A, axis.B, K, R, name=axis.name, solver=solver)
    return InverseOptimalResult(**{**res.__dict__, "target_poles": poles})


def inverse_optimal_design(model, targets: PoleTargets | dict | None = None, R=1.0, solver="CLARABEL"):
    """:func:`design_axis` for every axis of a stage model.

    ``targets`` is one :class:`PoleTargets` for all axes or a dict by axis name.
    Returns a dict ``{axis name: InverseOptimalResult}``.
    """
    out = {}
    for a in model.axes:
        t = targets.get(a.name) if isinstance(targets, dict) else targets
        out[a.name] = design_axis(a, t, R, solver)
    return out


def require_feasible(results):
    """Raise ``ValueError`` if the inverse problem of some axis has no solution."""
    for name, r in results.items():
        if not r.feasible:
            raise InputError(f"inverse optimal control: no Q >= 0 makes the designed gain of axis "
                             f"{name!r} LQR-optimal with R = {r.R:g} ({r.status}); not all pole "
                             f"locations are reachable by LQR: ask for less damping or a smaller "
                             f"frequency increase")
    return results


def mpc_state_weight(axis, Q_axis, input_state_weight=0.0):
    """Eq. (8) for one axis of the incremental form: ``diag(Q_i, 0_{n_d}, w_u)``.

    The paper leaves the input state unweighted (``w_u = 0``). With ``w_u = R_i`` (the
    inverse problem's input weight) the MPC's cost is the LQR cost the gain was designed
    for, ``x'Q_i x + u'R_i u``, plus ``gamma du^2``: as ``gamma -> 0`` the unconstrained MPC
    then tends to ``K_i`` acting on the delay-predicted state, and keeps its closed-loop
    poles (with ``w_u = 0`` the slow real pole misses the zero it should cancel; see
    docs/tuning.md).
    """
    n = axis.order
    Q_axis = np.asarray(Q_axis, float)
    if Q_axis.shape != (n, n):
        raise InputError(f"axis {axis.name!r}: Q must be {n} x {n}, got {Q_axis.shape}")
    if input_state_weight < 0:
        raise InputError("the input-state weight must not be negative")
    nt = n + axis.delay_samples + 1
    Q = np.zeros((nt, nt))
    Q[:n, :n] = 0.5 * (Q_axis + Q_axis.T)
    Q[-1, -1] = float(input_state_weight)
    return Q
