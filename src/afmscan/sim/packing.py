"""Flatten a controller design and a truth plant into the plain arrays the kernels take.

Per-axis arrays of different sizes are padded to the largest axis; the kernels loop
over each axis' true size only, so padding costs memory, not time.

Two sets of arrays describe the same loop:

* the design's own coordinates (``Ae``, ``Be``, ``Ce``, ``Me``, ``Nxi``, ``Phi``, ``K``,
  ``At``, ``Bt``, ``Ct``), which the plain-numpy twin :mod:`afmscan.sim._loop_numpy` runs
  as the reference;
* the compiled kernel's: the truth plant and the estimator's axis states in real modal
  coordinates (:func:`afmscan.stage.realization.block_diagonal_form`: 1 x 1 and 2 x 2
  blocks, about two multiply-adds per state and sample instead of one per state pair), and
  the linear terms folded onto them: ``q = Phi xi_e = Phi_z z + Phi_r reg + Phi_u u_prev -
  (Phi N_xi) r_e`` with ``Phi_z = Phi_x T`` (likewise ``K``), so the error state is never
  formed. The tests check that both give the same closed loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from ..stage.realization import block_diagonal_form

__all__ = ["LoopArrays", "LoopState", "pack_loop", "initial_state"]

CONTROLLER_MPC = 0
CONTROLLER_LINEAR = 1


@dataclass(frozen=True)
class LoopArrays:
    """Constant data of one closed loop (see :func:`pack_loop`)."""

    n_axes: int
    horizon: int
    # controller (per axis a)
    n_ctrl: np.ndarray      # (m,) axis order n_i
    nd_ctrl: np.ndarray     # (m,) delay register length
    Ae: np.ndarray          # (m, ne, ne) estimator A_o (ne = n_i + 1)
    Be: np.ndarray          # (m, ne)
    Ce: np.ndarray          # (m, ne)
    Me: np.ndarray          # (m, ne) filter gain
    gate: np.ndarray        # (m,) innovation gate, sensor V
    Nxi: np.ndarray         # (m, nt) steady-state map, nt = n_i + nd + 1
    Phi: np.ndarray         # (m, N, nt)
    Mfgm: np.ndarray        # (m, N, N) I - H/L
    invL: np.ndarray        # (m,)
    beta: np.ndarray        # (m,)
    K: np.ndarray           # (m, nt) linear law
    du_max: np.ndarray      # (m,) controller slew bound
    # truth plant (per axis)
    n_true: np.ndarray
    nd_true: np.ndarray
    At: np.ndarray          # (m, ntr, ntr)
    Bt: np.ndarray          # (m, ntr)
    Ct: np.ndarray          # (m, ntr)
    du_amp: float
    u_amp: float
    # options
    controller: int
    J_max: int
    tol: float
    warm_start: bool
    # the compiled kernel's modal / folded form (see module docstring)
    em_pairs: np.ndarray    # (m,) 2x2 blocks of the estimator's axis states (-1: dense, em_A)
    em_A2: np.ndarray       # (m, P, 4) block p (states 2p, 2p+1): [a11, a12, a21, a22]
    em_Ad: np.ndarray       # (m, ne) the 1x1 blocks (real modes, then the disturbance state)
    em_A: np.ndarray        # (m, ne, ne) the whole block-diagonal matrix (dense fallback)
    em_B: np.ndarray        # (m, ne)
    em_C: np.ndarray        # (m, ne)
    em_M: np.ndarray        # (m, ne)
    tm_pairs: np.ndarray    # (m,) 2x2 blocks of the truth plant (-1: dense, tm_A)
    tm_A2: np.ndarray       # (m, P, 4)
    tm_Ad: np.ndarray       # (m, ntr)
    tm_A: np.ndarray        # (m, ntr, ntr)
    tm_B: np.ndarray        # (m, ntr)
    tm_C: np.ndarray        # (m, ntr)
    Phi_z: np.ndarray       # (m, N, n) Phi on the modal axis states
    Phi_r: np.ndarray       # (m, N, nd) Phi on the delay register (oldest first)
    Phi_u: np.ndarray       # (m, N) Phi on u(k-1)
    PhiN: np.ndarray        # (m, N) Phi N_xi
    K_z: np.ndarray         # (m, n)
    K_r: np.ndarray         # (m, nd)
    K_u: np.ndarray         # (m,)
    KN: np.ndarray          # (m,) K N_xi
    T_est: np.ndarray       # (m, n, n) axis states = T_est @ modal states (for the QP log)


@dataclass
class LoopState:
    """Mutable state of a closed loop, carried from one kernel call to the next.

    ``xhat_pred`` and ``x_true`` are in the coordinates of the backend that runs it (modal
    for the compiled kernel, the design's for the numpy twin): a state is not moved from one
    backend to the other. The initial state (all zero) is the same in both.
    """

    xhat_pred: np.ndarray   # (m, ne)
    reg_cmd: np.ndarray     # (m, 2 nd_max) commanded inputs; reg_cmd[a, p:p + nd] is the register,
    #                         oldest first (each input is written twice, at j and j + nd)
    reg_pos: np.ndarray     # (m,) int start of the register window
    u_prev: np.ndarray      # (m,)
    U: np.ndarray           # (m, N) last FGM solution
    x_true: np.ndarray      # (m, ntr)
    reg_true: np.ndarray    # (m, nd_true_max) ring buffer of applied input + drift
    reg_true_pos: np.ndarray
    u_app_prev: np.ndarray  # (m,)

    def copy(self):
        return LoopState(*(np.array(getattr(self, f)) for f in self.__dataclass_fields__))


def pack_loop(controller, truth, kind="mpc") -> LoopArrays:
    """Pack a :class:`~afmscan.control.mpc.StageController` and a truth plant.

    Parameters
    ----------
    controller : StageController
    truth : TruthPlant
    kind : {"mpc", "linear"}
        The FGM-solved MPC, or the saturated linear law of eq. (7).
    """
    if kind not in ("mpc", "linear"):
        raise InputError(f"unknown controller {kind!r}; use 'mpc' or 'linear'")
    axes = controller.axes
    m = len(axes)
    if truth.linear.n_inputs != m:
        raise InputError("truth plant and controller have different numbers of axes")
    N = controller.config.horizon
    ne = max(a.order + 1 for a in axes)
    nt = max(a.n_states for a in axes)
    t_axes = truth.linear.axes
    ntr = max(a.order for a in t_axes)
    f = np.zeros
    Ae, Be, Ce, Me = f((m, ne, ne)), f((m, ne)), f((m, ne)), f((m, ne))
    Nxi, Phi, Mf, K = f((m, nt)), f((m, N, nt)), f((m, N, N)), f((m, nt))
    At, Bt, Ct = f((m, ntr, ntr)), f((m, ntr)), f((m, ntr))
    nmax = max(a.order for a in axes)
    ndmax = max(a.delay_samples for a in axes)
    em_pairs, tm_pairs = np.zeros(m, np.int64), np.zeros(m, np.int64)
    em_A, em_B, em_C, em_M = f((m, ne, ne)), f((m, ne)), f((m, ne)), f((m, ne))
    tm_A, tm_B, tm_C = f((m, ntr, ntr)), f((m, ntr)), f((m, ntr))
    Phi_z, Phi_r, Phi_u, PhiN = f((m, N, nmax)), f((m, N, ndmax)), f((m, N)), f((m, N))
    K_z, K_r, K_u, KN = f((m, nmax)), f((m, ndmax)), f(m), f(m)
    T_est = f((m, nmax, nmax))
    for k, (a, ta) in enumerate(zip(axes, t_axes)):
        e = a.estimator
        n1 = a.order + 1
        Ae[k, :n1, :n1] = e.Ao
        Be[k, :n1] = e.Bo[:, 0]
        Ce[k, :n1] = e.Co[0]
        Me[k, :n1] = e.M
        s = a.n_states
        Nxi[k, :s] = a.N_xi
        Phi[k, :, :s] = a.Phi
        Mf[k] = a.fgm.M
        K[k, :s] = a.K
        n = ta.order
        At[k, :n, :n] = ta.A
        Bt[k, :n] = ta.B[:, 0]
        Ct[k, :n] = ta.C[0]
        # the kernel's modal / folded form
        tb = block_diagonal_form(ta.A, ta.B, ta.C)
        tm_pairs[k] = tb.n_pairs
        tm_A[k, :n, :n], tm_B[k, :n], tm_C[k, :n] = tb.A, tb.B[:, 0], tb.C[0]
        na, nd = a.order, a.delay_samples
        eb = block_diagonal_form(e.Ao[:na, :na], e.Bo[:na], e.Co[:, :na])
        em_pairs[k] = eb.n_pairs
        em_A[k, :na, :na] = eb.A
        em_A[k, na, na] = e.Ao[na, na]
        em_B[k, :na], em_C[k, :na], em_C[k, na] = eb.B[:, 0], eb.C[0], e.Co[0, na]
        em_M[k, :na], em_M[k, na] = eb.T_inv @ e.M[:na], e.M[na]
        T_est[k, :na, :na] = eb.T
        Phi_z[k, :, :na] = a.Phi[:, :na] @ eb.T
        Phi_r[k, :, :nd] = a.Phi[:, na:na + nd]
        Phi_u[k] = a.Phi[:, na + nd]
        PhiN[k] = a.Phi @ a.N_xi
        K_z[k, :na] = a.K[:na] @ eb.T
        K_r[k, :nd] = a.K[na:na + nd]
        K_u[k] = a.K[na + nd]
        KN[k] = a.K @ a.N_xi
    cfg = controller.config
    return LoopArrays(
        m, N,
        np.array([a.order for a in axes]), np.array([a.delay_samples for a in axes]),
        Ae, Be, Ce, Me, np.full(m, float(controller.config.estimator.innovation_gate_V)), Nxi, Phi, Mf,
        np.array([a.fgm.inv_L for a in axes]), np.array([a.fgm.beta for a in axes]), K,
        np.array([a.du_max_V for a in axes]),
        np.array([a.order for a in t_axes]), np.array([a.delay_samples for a in t_axes]),
        At, Bt, Ct, float(truth.config.du_max_V), float(truth.config.u_max_V),
        CONTROLLER_MPC if kind == "mpc" else CONTROLLER_LINEAR,
        int(cfg.J_max), float(cfg.fgm_tol_V), bool(cfg.warm_start),
        em_pairs, *_blocks(em_A, em_pairs), em_A, em_B, em_C, em_M,
        tm_pairs, *_blocks(tm_A, tm_pairs), tm_A, tm_B, tm_C,
        Phi_z, Phi_r, Phi_u, PhiN, K_z, K_r, K_u, KN, T_est,
    )


def _blocks(A, pairs):
    """The 2 x 2 blocks (m, P, 4) and the diagonal (m, n) of block-diagonal matrices A (m, n, n)."""
    m, n, _ = A.shape
    A2 = np.zeros((m, max(1, int(pairs.max(initial=0))), 4))
    for a in range(m):
        for p in range(int(pairs[a])):
            i = 2 * p
            A2[a, p] = A[a, i, i], A[a, i, i + 1], A[a, i + 1, i], A[a, i + 1, i + 1]
    return A2, np.ascontiguousarray(np.diagonal(A, axis1=1, axis2=2))


def initial_state(arrays: LoopArrays) -> LoopState:
    """A loop at rest at the origin (all states zero)."""
    m = arrays.n_axes
    return LoopState(
        np.zeros((m, arrays.Ae.shape[1])),
        np.zeros((m, 2 * int(arrays.nd_ctrl.max()))), np.zeros(m, np.int64), np.zeros(m),
        np.zeros((m, arrays.horizon)),
        np.zeros((m, arrays.At.shape[1])),
        np.zeros((m, int(arrays.nd_true.max()))), np.zeros(m, np.int64), np.zeros(m),
    )
