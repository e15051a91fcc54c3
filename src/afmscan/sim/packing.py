"""Flatten a controller design and a truth plant into the plain arrays the kernels take.

Per-axis arrays of different sizes are padded to the largest axis; the kernels loop
over each axis' true size only, so padding costs memory, not time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError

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


@dataclass
class LoopState:
    """Mutable state of a closed loop, carried from one kernel call to the next."""

    xhat_pred: np.ndarray   # (m, ne)
    reg_cmd: np.ndarray     # (m, nd_max) ring buffer of commanded inputs
    reg_pos: np.ndarray     # (m,) int ring index of the oldest element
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
    )


def initial_state(arrays: LoopArrays) -> LoopState:
    """A loop at rest at the origin (all states zero)."""
    m = arrays.n_axes
    return LoopState(
        np.zeros((m, arrays.Ae.shape[1])),
        np.zeros((m, int(arrays.nd_ctrl.max()))), np.zeros(m, np.int64), np.zeros(m),
        np.zeros((m, arrays.horizon)),
        np.zeros((m, arrays.At.shape[1])),
        np.zeros((m, int(arrays.nd_true.max()))), np.zeros(m, np.int64), np.zeros(m),
    )
