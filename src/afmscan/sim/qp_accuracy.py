"""How well the FGM solves the QPs its closed loop poses: solution error and cost gap against DAQP.

The QP of a sample is the paper's eq. (6), ``min J(U) = 1/2 U'HU + q'U`` with ``q = Phi xi_e``
and ``|U_i| <= du_max``, in the MIMO ordering of :func:`afmscan.sim.qp_log.qp_log_arrays`.
``U*`` is its exact solution (DAQP, :func:`afmscan.control.reference_solvers.solve_daqp`) and
``U`` what the FGM returned. Two figures per QP:

* **solution error** ``||U - U*||_2 / max(||U*||_2, du_max)``: relative to the solution, with
  the slew bound as the floor for the QPs of a loop at rest (``U*`` near zero);
* **relative cost gap** ``(J(U) - J*) / max(|J*|, J_floor)``, ``J_floor = 1/2 mu du_max^2``
  (``mu`` = smallest eigenvalue of ``H``). ``J* <= 0`` always (``U = 0`` is feasible), and
  ``J*`` is near zero only for the noise-driven QPs of a loop at rest, where a ratio to
  ``|J*|`` would measure noise: the floor is the cost of a move of norm ``du_max`` along
  ``H``'s flattest direction, the smallest cost scale of a move that matters (it matches the
  error's floor: an unconstrained QP with ``||U*|| >= du_max`` has ``|J*| >= J_floor``). With
  it, ``gap <= kappa(H) err^2``.

A QP is *active* when some ``|U*_i| >= du_max (1 - 1e-9)``.

:func:`qp_accuracy` measures a logged run; :func:`step_qp_accuracy` is the issue's target set:
the QPs that an 8 um step on both axes logs over 30 ms of its own (FGM) closed loop;
:func:`simulate_exact` runs the closed loop with every QP solved exactly;
:func:`fgm_vs_exact` compares a step run with the same run solved exactly (``afmscan step
--json``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .._shared.errors import InputError
from ..control.reference_solvers import solve_daqp
from .closed_loop import simulate
from .qp_log import qp_log_arrays
from .settling import settle_time_relative
from .step import step_response

__all__ = ["simulate_exact", "solution_metrics", "summarize_metrics", "exact_solutions", "qp_accuracy", "step_qp_accuracy",
           "fgm_vs_exact", "PERCENTILES", "EXACT_SECONDS_PER_SAMPLE"]

#: The percentiles reported (``max`` is the 100th).
PERCENTILES = (50, 99, 100)
#: Budgeted seconds per sample of :func:`fgm_vs_exact`: the exact closed loop (DAQP from Python
#: every sample, measured 175-190 us) and DAQP on every logged QP (10-20 us), rounded up.
EXACT_SECONDS_PER_SAMPLE = 3e-4


# --------------------------------------------------------------------------------------
# exact closed loop

def simulate_exact(controller, truth, setpoints_m, seed=0, disturb=True, log_qp=False):
    """Closed loop with the QP solved exactly (DAQP) every sample.

    Same plant, estimator, error state, warm-start bookkeeping and amplifier as
    :func:`afmscan.sim.closed_loop.simulate` (this is :mod:`afmscan.sim._loop_numpy` with
    the FGM replaced by DAQP), so its results differ from ``simulate(..., J_max large)``
    only by the FGM's residual error. Plain Python per sample: about 50-100 us per sample.

    With ``log_qp`` the result's ``qp`` holds per-axis error states ``xi``, the warm starts
    ``U0`` (previous solution shifted, projected) and the exact solutions ``U``, as
    :func:`~afmscan.sim.closed_loop.simulate` logs them.

    Returns
    -------
    ClosedLoopResult
        ``kind = "mpc-exact"``; ``iterations`` are zero.
    """
    r_m = np.atleast_2d(np.asarray(setpoints_m, float))
    m = controller.model.n_inputs
    if r_m.shape[1] != m or not np.all(np.isfinite(r_m)):
        raise InputError(f"setpoints_m must be finite with shape (n_samples, {m})")
    axes = controller.axes

    def exact(a, q, U0):
        return solve_daqp(axes[a].H, q, axes[a].du_max_V)

    res = simulate(controller, truth, r_m, "mpc", seed, disturb, log_qp=log_qp, qp_solver=exact)
    return replace(res, kind="mpc-exact")


def exact_solutions(H, Q, du_max):
    """DAQP's solution of every QP ``1/2 U'HU + q'U``, ``|U| <= du_max``, for the rows ``q`` of ``Q``."""
    Hc = np.array(H, float, order="C")
    return np.array([solve_daqp(Hc, q, du_max) for q in np.atleast_2d(Q)])


def solution_metrics(H, Q, U, U_star, du_max, mu=None):
    """Per-QP solution error, relative cost gap and activity (module docstring).

    Parameters
    ----------
    H : ndarray (n, n)
    Q, U, U_star : ndarray (n_qp, n)
        Linear terms, the FGM's solutions, the exact solutions.
    du_max : float
    mu : float, optional
        Smallest eigenvalue of ``H`` (computed when not given).

    Returns
    -------
    dict of ndarray (n_qp,)
        ``error``, ``cost_gap``, ``active`` (bool), ``cost_star`` (``J*``) and ``move_error_V``
        (largest ``|U_i - U*_i|``, volts).
    """
    H = np.asarray(H, float)
    Q, U, Us = (np.atleast_2d(np.asarray(a, float)) for a in (Q, U, U_star))
    if not (Q.shape == U.shape == Us.shape and Q.shape[1] == H.shape[0]):
        raise InputError("Q, U and U_star must all be (n_qp, n) with n the size of H")
    if mu is None:
        mu = float(np.linalg.eigvalsh(H)[0])
    du = float(du_max)

    def cost(V):
        return 0.5 * np.einsum("ki,ij,kj->k", V, H, V) + np.einsum("ki,ki->k", Q, V)

    J, Js = cost(U), cost(Us)
    floor = 0.5 * float(mu) * du * du
    return {
        "error": np.linalg.norm(U - Us, axis=1) / np.maximum(np.linalg.norm(Us, axis=1), du),
        "cost_gap": (J - Js) / np.maximum(np.abs(Js), floor),
        "active": np.any(np.abs(Us) >= du * (1 - 1e-9), axis=1),
        "cost_star": Js,
        "move_error_V": np.max(np.abs(U - Us), axis=1),
    }


def _pct(x):
    x = np.asarray(x, float)
    if x.size == 0:
        return None
    return {("max" if p == 100 else f"p{p}"): float(np.percentile(x, p)) for p in PERCENTILES}


def summarize_metrics(metrics):
    """p50 / p99 / max of the error and the cost gap, overall and on the active QPs.

    Returns
    -------
    dict
        ``n_qp``, ``n_active``, ``error``, ``cost_gap``, ``error_active``, ``cost_gap_active``
        (``None`` without active QPs), ``max_move_error_V``.
    """
    act = np.asarray(metrics["active"], bool)
    return {
        "n_qp": int(act.size), "n_active": int(act.sum()),
        "error": _pct(metrics["error"]), "cost_gap": _pct(metrics["cost_gap"]),
        "error_active": _pct(metrics["error"][act]), "cost_gap_active": _pct(metrics["cost_gap"][act]),
        "max_move_error_V": float(np.max(metrics["move_error_V"])) if act.size else None,
    }


def qp_accuracy(controller, result, samples=None):
    """Solution error and cost gap of the QPs a closed-loop run logged, against DAQP.

    Parameters
    ----------
    controller : StageController
    result : ClosedLoopResult
        Simulated with ``log_qp=True`` (the FGM's own closed loop).
    samples : slice or index array, optional
        Which samples to measure (default all).

    Returns
    -------
    summary : dict
        :func:`summarize_metrics`, plus ``kappa`` and ``J_max``.
    arrays : dict
        The MIMO QP log (:func:`~afmscan.sim.qp_log.qp_log_arrays`) of the measured samples,
        with ``q``, ``U_star`` and the per-QP ``metrics``.
    """
    arr = qp_log_arrays(controller, result)
    sel = slice(None) if samples is None else samples
    xi, U = arr["xi_e"][sel], arr["U"][sel]
    if len(xi) == 0:
        raise InputError("no QPs to measure")
    du = float(arr["du_max"])
    Q = xi @ arr["Phi"].T
    if "q_preview" in arr:           # a run with reference preview (afmscan.control.preview)
        Q = Q + arr["q_preview"][sel]
    Us = exact_solutions(arr["H"], Q, du)
    met = solution_metrics(arr["H"], Q, U, Us, du, float(np.linalg.eigvalsh(arr["H"])[0]))
    m = len(controller.axes)
    met["first_move_error_V"] = np.max(np.abs(U[:, :m] - Us[:, :m]), axis=1)     # time-ordered: the applied moves
    summary = summarize_metrics(met)
    summary.update(kappa=float(controller.kappa), J_max=int(controller.config.J_max),
                   max_first_move_error_V=float(met["first_move_error_V"].max()))
    return summary, {**arr, "xi_e": xi, "U": U, "U0": arr["U0"][sel], "q": Q, "U_star": Us, "metrics": met}


def step_qp_accuracy(controller, truth, amplitude_m=8e-6, duration_s=0.03, seed=0):
    """The issue's accuracy set: every QP of an ``amplitude_m`` step on all axes, over
    ``duration_s`` of the FGM's own closed loop from the step (``k = 0``) on.

    Returns
    -------
    dict
        :func:`qp_accuracy`'s summary, with ``amplitude_m``, ``duration_s`` and ``seed``.
    """
    res = step_response(controller, truth, amplitude_m, controller.model.axis_names, duration_s, "mpc", seed,
                        log_qp=True)
    summary, _ = qp_accuracy(controller, res)
    summary.update(amplitude_m=float(amplitude_m), duration_s=float(duration_s), seed=int(seed))
    return summary


def fgm_vs_exact(controller, truth, result, amplitude_m, axes, seed=0, transient_s=None):
    """How far a step run with the FGM is from the same run with every QP solved exactly.

    Parameters
    ----------
    controller : StageController
    truth : TruthPlant
    result : ClosedLoopResult
        The FGM's own run of the step, simulated with ``log_qp=True``.
    amplitude_m : float
    axes : sequence of str
        The stepped axes.
    seed : int
        The run's seed (the exact run uses the same disturbances).
    transient_s : float, optional
        End of the transient: default the 1 % settling time of the slower axis with the
        exact QP (the whole run if it never settles).

    Returns
    -------
    dict
        ``qp`` (:func:`qp_accuracy` over every sample from the step on), ``qp_transient``
        (the same over the transient), ``transient_s``, ``max_output_deviation_m`` and
        ``max_output_deviation_rel`` (largest ``|y_FGM - y_exact|`` of the true position,
        over the stepped axes, absolute and as a fraction of the step).
    """
    r_m = result.r_m
    exact = simulate_exact(controller, truth, r_m, seed=seed)
    names = result.axis_names
    sel = [names.index(a) for a in axes]
    if transient_s is None:
        ts = [settle_time_relative(exact.t_s, exact.y_m[:, k], amplitude_m, 0.0) for k in sel]
        transient_s = float(exact.t_s[-1]) if any(t is None for t in ts) else max(ts)
    n_tr = max(1, min(len(result.t_s), int(round(transient_s / controller.model.Ts_s)) + 1))
    whole, _ = qp_accuracy(controller, result)
    trans, _ = qp_accuracy(controller, result, slice(0, n_tr))
    dev = float(np.max(np.abs(result.y_true_m[:, sel] - exact.y_true_m[:, sel])))
    return {"qp": whole, "qp_transient": trans, "transient_s": float(transient_s),
            "max_output_deviation_m": dev, "max_output_deviation_rel": dev / abs(float(amplitude_m))}
