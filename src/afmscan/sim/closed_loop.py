"""Closed-loop simulation API: setpoints in metres in, trajectories out."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from .._shared.kernels import BACKENDS, kernel_module
from ..stage.disturbance_stream import DisturbanceStream
from .packing import LoopArrays, LoopState, initial_state, pack_loop

__all__ = ["ClosedLoopResult", "simulate", "run_arrays", "BACKENDS"]



@dataclass(frozen=True)
class ClosedLoopResult:
    """Per-sample log of a closed-loop run. Voltages are in control/sensor volts.

    Attributes
    ----------
    t_s : ndarray (n,)
    r_V, y_V, u_V, du_V, dhat_V : ndarray (n, m)
        Setpoint and measured output (sensor V), commanded input and increment
        (control V), disturbance estimate (sensor V).
    active : ndarray of bool (n, m)
        A slew constraint was active: any move of the QP solution at its bound (MPC) or
        the linear law's move clipped (linear).
    iterations : ndarray of int (n, m)
        FGM iterations used (0 for the linear law).
    sensor_m_per_V : float
    axis_names : tuple of str
    kind : str
    qp : dict or None
        With ``log_qp``: per-axis error states ``xi`` (n, m, n_states), FGM initial
        iterates ``U0`` and solutions ``U`` (n, m, N); with preview also the reference
        increments ``delta`` (n, m, N) of the linear term ``Phi xi - Psi delta``.
    y_true_V : ndarray (n, m) or None
        Where the stage really was (the truth plant's noise-free output), sensor V.
    """

    t_s: np.ndarray
    r_V: np.ndarray
    y_V: np.ndarray
    u_V: np.ndarray
    du_V: np.ndarray
    dhat_V: np.ndarray
    active: np.ndarray
    iterations: np.ndarray
    sensor_m_per_V: float
    axis_names: tuple
    kind: str
    qp: dict | None = None
    y_true_V: np.ndarray | None = None

    @property
    def y_m(self):
        """Measured position in metres."""
        return self.y_V * self.sensor_m_per_V

    @property
    def y_true_m(self):
        """True position in metres (the measured one where it was not logged)."""
        return (self.y_V if self.y_true_V is None else self.y_true_V) * self.sensor_m_per_V

    @property
    def r_m(self):
        """Setpoint in metres."""
        return self.r_V * self.sensor_m_per_V


def _kernel(backend):
    return kernel_module(__package__, "loop", backend).run_block


def run_arrays(arrays: LoopArrays, state: LoopState, r_V, drift_V, noise_V, backend="numba",
               log_qp=False, stop_bound_V=None, stop_hold=0, sensor_gain=None, qp_solver=None,
               preview=False, r_ahead_V=None):
    """Run the kernel on packed arrays for ``len(r_V)`` samples, updating ``state`` in place.

    With ``preview`` the controller also sees, at every sample ``k``, the next ``N`` setpoints
    ``r(k+1) .. r(k+N)`` (:mod:`afmscan.control.preview`): those inside the block come from
    ``r_V``, the ``N`` after it from ``r_ahead_V`` (shape (N, m); default: the block's last
    setpoint held). Without it the controller sees ``r(k)`` only, as if the reference held.

    ``sensor_gain`` (n, m) scales the true position in the measurement (1 normally, 0
    while the sensor drops out); default all ones. ``qp_solver(a, q, U0)`` replaces the
    FGM by an exact solver (numpy backend only). With ``stop_hold > 0`` the run ends early, once the measured error has stayed within
    ``stop_bound_V`` (per axis, sensor V) on every axis for ``stop_hold`` samples.

    Returns
    -------
    dict of ndarray
        ``y``, ``y_true`` (noise-free stage output), ``u``, ``du``, ``dhat``, ``active``,
        ``iters``, each (n_done, m); with ``log_qp`` also ``xi`` (n, m, n_states) per-axis
        error state, ``U0`` and ``U`` (n, m, N), the FGM's initial iterate and solution
        (and, with ``preview``, ``delta`` (n, m, N), the increments the linear term saw);
        and ``n_done``, the samples actually run.
    """
    r = np.ascontiguousarray(r_V, dtype=float)
    n, m = r.shape
    N = arrays.horizon
    if preview:
        ahead = np.repeat(r[-1:], N, axis=0) if r_ahead_V is None else np.asarray(r_ahead_V, float)
        if ahead.shape != (N, m):
            raise InputError(f"r_ahead_V must have shape ({N}, {m}): the {N} setpoints after the block")
        r = np.ascontiguousarray(np.vstack([r, ahead]))
    elif r_ahead_V is not None:
        raise InputError("r_ahead_V is only read with preview=True")
    logs = {k: np.zeros((n, m)) for k in ("y", "u", "du", "dhat")}
    logs["active"] = np.zeros((n, m), dtype=np.bool_)
    logs["iters"] = np.zeros((n, m), dtype=np.int64)
    logs["y_true"] = np.zeros((n, m))
    bound = np.full(m, np.inf) if stop_bound_V is None else np.broadcast_to(
        np.asarray(stop_bound_V, float), (m,)).copy()
    nq = n if log_qp else 0
    logs["xi"] = np.zeros((nq, m, arrays.Nxi.shape[1]))
    logs["U0"] = np.zeros((nq, m, arrays.horizon))
    logs["U"] = np.zeros((nq, m, arrays.horizon))
    a, s = arrays, state
    extra = {}
    if qp_solver is not None:
        if backend != "numpy":
            raise InputError("an exact qp_solver runs on the numpy backend only")
        extra["qp_solver"] = qp_solver
    n_done = _kernel(backend)(
        a.n_ctrl, a.nd_ctrl, a.Ae, a.Be, a.Ce, a.Me, a.gate, a.Nxi, a.Phi, a.Mfgm, a.invL, a.beta, a.K,
        a.du_max, a.n_true, a.nd_true, a.At, a.Bt, a.Ct, a.du_amp, a.u_amp, a.controller,
        a.J_max, a.tol, a.warm_start, a.Psi, a.Kp, bool(preview),
        a.em_pairs, a.em_A2, a.em_Ad, a.em_A, a.em_B, a.em_C, a.em_M,
        a.tm_pairs, a.tm_A2, a.tm_Ad, a.tm_A, a.tm_B, a.tm_C,
        a.Phi_z, a.Phi_r, a.Phi_u, a.PhiN, a.K_z, a.K_r, a.K_u, a.KN, a.T_est,
        s.xhat_pred, s.reg_cmd, s.reg_pos, s.u_prev, s.U, s.x_true, s.reg_true, s.reg_true_pos,
        s.u_app_prev,
        r, np.ascontiguousarray(drift_V, dtype=float), np.ascontiguousarray(noise_V, dtype=float),
        np.ones((n, m)) if sensor_gain is None else np.ascontiguousarray(sensor_gain, dtype=float),
        logs["y"], logs["u"], logs["du"], logs["dhat"], logs["active"], logs["iters"],
        bool(log_qp), logs["xi"], logs["U0"], logs["U"],
        logs["y_true"], bound, int(stop_hold), **extra,
    )
    if not log_qp:
        for k in ("xi", "U0", "U"):
            del logs[k]
    elif preview:                    # the QP's linear term is Phi xi - Psi delta
        d = np.diff(r, axis=0)
        logs["delta"] = np.stack([d[i:i + n] for i in range(N)], axis=2)
    if n_done < n:
        logs = {k: v[:n_done] for k, v in logs.items()}
    logs["n_done"] = int(n_done)
    return logs


def simulate(controller, truth, setpoints_m, kind="mpc", seed=0, disturb=True, backend="numba",
             log_qp=False, qp_solver=None, preview=False):
    """Simulate the closed loop tracking ``setpoints_m`` from rest at the origin.

    Parameters
    ----------
    controller : StageController
        From :func:`afmscan.control.mpc.design_controller`.
    truth : TruthPlant
        What the stage really is (:func:`afmscan.stage.truth.truth_plant`).
    setpoints_m : ndarray, shape (n_samples, n_axes)
        Setpoint of each axis at each 40 us sample, metres.
    kind : {"mpc", "linear"}
        FGM-solved MPC or the saturated linear law (eq. 7).
    seed : int
        Seed of drift and sensor noise.
    disturb : bool
        Include drift and sensor noise.
    backend : {"numba", "numpy"}
    log_qp : bool
        Also keep every sample's QP data (error state, warm start, solution).
    qp_solver : callable(a, q, U0), optional
        Solve each QP exactly with this instead of the FGM (implies the numpy backend).
    preview : bool
        The controller sees the next ``N`` setpoints at every sample (the last one held
        after the end); see :mod:`afmscan.control.preview`.

    Returns
    -------
    ClosedLoopResult
    """
    r_m = np.atleast_2d(np.asarray(setpoints_m, float))
    m = controller.model.n_inputs
    if r_m.ndim != 2 or r_m.shape[1] != m:
        raise InputError(f"setpoints_m must have shape (n_samples, {m})")
    if not np.all(np.isfinite(r_m)):
        raise InputError("setpoints must be finite")
    m_per_V = controller.model.sensor_m_per_V
    r_V = r_m / m_per_V
    n = r_V.shape[0]
    arrays = pack_loop(controller, truth, kind)
    state = initial_state(arrays)
    stream = DisturbanceStream(truth, seed, disturb)
    drift, noise = stream.peek(n)
    if qp_solver is not None:
        backend = "numpy"
    logs = run_arrays(arrays, state, r_V, drift, noise, backend, log_qp, sensor_gain=stream.peek_gain(n),
                      qp_solver=qp_solver, preview=preview)
    t = np.arange(n) * controller.model.Ts_s
    qp = {k: logs[k] for k in ("xi", "U0", "U", "delta") if k in logs} if log_qp else None
    return ClosedLoopResult(t, r_V, logs["y"], logs["u"], logs["du"], logs["dhat"], logs["active"],
                            logs["iters"], m_per_V, controller.model.axis_names, kind, qp, logs["y_true"])
