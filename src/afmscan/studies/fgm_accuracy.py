"""FGM accuracy against iterations and word size on closed-loop QPs (the paper's Fig. 4).

For a controller (N, weights), :func:`trajectory_qps` runs the closed loop of a step with
the exact QP (:func:`afmscan.sim.qp_accuracy.simulate_exact`) and keeps, at sample times
spread over the transient, the paper's MIMO QP data: error state ``xi_e``, the warm start
the loop would use and the exact solution ``U*``. :func:`fgm_accuracy` then runs Algorithm 1
from the same starts for ``J = 0..J_max`` iterations

* in float64 (numpy, the arithmetic of :func:`afmscan.control.fgm.fgm_solve`),
* in fixed point at each word size (:mod:`afmscan.control.fixed_point`, numba, integer),

and reports ``||U_J - U*||_2`` (volts; max and median over the sampled QPs) beside the
a posteriori Richter bound (:func:`afmscan.studies.fgm_bounds.richter_error_bound`), and the
smallest word size whose error at ``J_check`` (default 20) is, on every sampled QP, within
10 % of float's on that QP or below the tolerance: below it, ``J_check`` iterations fail
because of the word size.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from ..control.fgm import fgm_constants, fgm_data
from .fgm_bounds import (PRECONDITIONERS, certified_contraction, certified_iterations, fgm_rate, precondition,
                         richter_error_bound)
from ..control.fixed_point import design_fixed_point, fgm_fixed, state_scaling
from .._shared.budget import check_budget
from ..control import design_controller, MPCConfig
from ..control.controller_budget import check_controller_budget
from ..control.fixed_point import round_shift
from ..control.mpc import design_controller_with_weights
from ..export.hardware_budget import budget_for_controller, HardwareConfig
from ..sim.qp_accuracy import simulate_exact
from ..sim.qp_log import qp_log_arrays
from ..sim.sim_budget import check_samples
from ..sim.step import step_setpoints
from ..stage.truth import truth_plant
from .tuning import axis_state_weights, inverse_design
from dataclasses import replace
from .._shared.validate import check_choice

__all__ = ["trajectory_qps", "fgm_float_history", "fgm_accuracy", "conditioning_report", "fgm_study",
           "DEFAULT_STUDY_GAMMAS"]


def trajectory_qps(controller, truth, amplitude_m=5e-6, duration_s=0.03, seed=0, n_states=25,
                   window_s=0.01):
    """QPs of a closed-loop step (exact QP every sample), in the paper's MIMO ordering.

    Returns
    -------
    dict
        ``H``, ``Phi``, ``du_max``, ``L``, ``mu``, ``beta``; ``xi_e`` (all samples),
        ``index`` (the sampled times), ``t_s``, ``U0`` (warm starts) and ``U_star`` at the
        sampled times.
    """
    model = controller.model
    r = step_setpoints(model, amplitude_m, model.axis_names, duration_s)
    res = simulate_exact(controller, truth, r, seed=seed, log_qp=True)
    arr = qp_log_arrays(controller, res)
    n = len(res.t_s)
    last = max(1, min(n - 1, int(round(window_s / model.Ts_s))))
    idx = np.unique(np.linspace(0, last, int(n_states)).round().astype(int))
    return {"H": arr["H"], "Phi": arr["Phi"], "du_max": float(arr["du_max"]), "L": float(arr["L"]),
            "mu": float(arr["mu"]), "beta": float(arr["beta"]), "xi_e": arr["xi_e"], "index": idx,
            "t_s": res.t_s[idx], "U0": arr["U0"][idx], "U_star": arr["U"][idx]}


def fgm_float_history(H, q, U0, lb, ub, J, L=None, mu=None):
    """Algorithm 1 in float64 for a batch of QPs; every iterate, shape (K, J + 1, n)."""
    d = fgm_data(H, L, mu)
    M, beta = d.M, d.beta
    f = np.asarray(q, float) * d.inv_L
    U = np.clip(np.asarray(U0, float), lb, ub)
    v = U.copy()
    out = np.empty((U.shape[0], int(J) + 1, U.shape[1]))
    out[:, 0] = U
    for j in range(int(J)):
        Un = np.clip(v @ M.T - f, lb, ub)
        v = (1.0 + beta) * Un - beta * U
        U = Un
        out[:, j + 1] = U
    return out


def _agg(err):
    return {"max": err.max(axis=0).tolist(), "median": np.median(err, axis=0).tolist()}


def fgm_accuracy(qps, word_sizes=(16, 20, 24, 28, 32), J=100, start="warm", scaling="steady-state",
                 controller=None, J_check=20, tol_rel=1e-3, match=1.1, iterate_int_bits=3,
                 guard_bits=4, precond="none"):
    """Error of float and fixed-point Algorithm 1 against the exact solution, J = 0..J.

    Parameters
    ----------
    qps : dict
        From :func:`trajectory_qps`.
    word_sizes : sequence of int
    J : int
        Largest iteration count.
    start : {"warm", "cold"}
        Initial iterate: the closed loop's warm start, or zero.
    scaling : {"steady-state", "none"}
        State scaling ``T`` (needs ``controller`` for the steady state).
    J_check : int
        Iteration count at which the word size is judged (the paper's J_max = 20).
    tol_rel : float
        Accuracy target ``||U - U*|| <= tol_rel * du_max``.
    match : float
        A word size "matches float" when its error at ``J_check`` is at most ``match``
        times the float error.
    precond : str
        Diagonal preconditioner applied to the QP before quantising
        (:func:`afmscan.studies.fgm_bounds.precondition`), ``"none"`` by default.

    Returns
    -------
    dict
        JSON-friendly; see module docstring.
    """
    if start not in ("warm", "cold"):
        raise InputError("start must be 'warm' or 'cold'")
    J = int(J)
    if J < 1 or J_check > J:
        raise InputError("need J >= J_check >= 1")
    H, Phi, du = qps["H"], qps["Phi"], qps["du_max"]
    n = H.shape[0]
    xi_all = qps["xi_e"]
    xi = xi_all[qps["index"]]
    q = xi @ Phi.T
    U_star = qps["U_star"]
    U0 = qps["U0"] if start == "warm" else np.zeros_like(U_star)
    pre = precondition(H, precond)
    D = pre.D
    Hs, Phis, ub = pre.H, D[:, None] * Phi, du / D
    ws = np.linalg.eigvalsh(Hs)
    Ls, mus = float(ws[-1]), float(ws[0])
    W0 = U0 / D
    hist = fgm_float_history(Hs, q * D, W0, -ub, ub, J, Ls, mus) * D
    err_f = np.linalg.norm(hist - U_star[:, None, :], axis=2)
    bound = richter_error_bound(Hs, q * D, W0, U_star / D, J, Ls, mus)
    bound_U = bound * D.max()                   # ||D w|| <= max D ||w||
    T = state_scaling(controller, method=scaling) if controller is not None else np.ones(xi.shape[1])
    z_max = float(np.max(np.abs(xi_all * T)))
    fixed, e_fixed = {}, {}
    for W in word_sizes:
        fp = design_fixed_point(Hs, Phis, du, int(W), T, z_max, Ls, mus, ub=ub,
                                iterate_int_bits=iterate_int_bits, guard_bits=guard_bits)
        Z = fp.quantize_state(xi)
        Ui = fp.quantize_iterate(W0)
        h = fgm_fixed(fp, Z, Ui, J)
        Uv = fp.to_volts(h) * D
        e = np.linalg.norm(Uv - U_star[:, None, :], axis=2)
        e_fixed[int(W)] = e
        fixed[str(int(W))] = {**_agg(e), "formats": fp.formats(),
                              "saturated_f": int(np.sum(np.abs(_f_int(fp, Z)) >= fp.fmt_v.max_int))}
    kappa = Ls / mus
    tol = tol_rel * du
    e_float = float(err_f[:, J_check].max())
    at = {str(W): fixed[str(W)]["max"][J_check] for W in map(int, word_sizes)}
    # per QP: the word size is good enough when, on every sampled QP, its error at J_check
    # is within `match` of float's on that QP, or below the tolerance
    lim = np.maximum(tol, match * err_f[:, J_check])
    ok = {str(W): bool(np.all(e_fixed[W][:, J_check] <= lim)) for W in map(int, word_sizes)}
    worst = {str(W): float(np.max(e_fixed[W][:, J_check] / lim)) for W in map(int, word_sizes)}
    need = None
    for W in sorted(map(int, word_sizes)):
        if all(ok[str(w)] for w in map(int, word_sizes) if w >= W):
            need = W
            break
    return {
        "kappa": kappa, "L": Ls, "mu": mus, "beta": fgm_constants(Ls, mus)[1],
        "n_variables": n, "n_qps": int(len(xi)), "t_s": np.asarray(qps["t_s"]).tolist(),
        "start": start, "scaling": scaling, "precondition": pre.summary(),
        "z_max": z_max, "du_max_V": du,
        "iterations": list(range(J + 1)),
        "float": _agg(err_f), "fixed": fixed, "richter_bound": _agg(bound_U),
        "rate": fgm_rate(kappa, np.arange(J + 1)).tolist(),
        "J_check": int(J_check), "tolerance_V": tol,
        "at_J_check": {"float": e_float, "fixed": at, "richter_bound": float(bound_U[:, J_check].max()),
                       "certified_contraction": float(certified_contraction(kappa, J_check)),
                       "ok": ok, "worst_ratio_to_limit": worst},
        "float_meets_tolerance": bool(e_float <= tol),
        "bits_needed": need,
    }


def conditioning_report(controller, J_check=20, eps=1e-3):
    """kappa of the MIMO Hessian under each diagonal preconditioner, per axis (separate FGM
    constants per axis), and what ``J_check`` iterations certify (module ``fgm_bounds``).

    Returns
    -------
    dict
        ``kappa`` {method: kappa after}, ``kappa_axes``, ``certified_contraction`` and
        ``certified_iterations`` (for ``eps``) with and without the best preconditioner.
    """
    H, _, _ = controller.mimo_qp()
    m = len(controller.axes)
    N = H.shape[0] // m
    groups = [np.arange(N) * m + k for k in range(m)]
    kap = {meth: precondition(H, meth, groups).kappa_after for meth in PRECONDITIONERS}
    best = min(kap, key=kap.get)
    k0 = kap["none"]
    k_axes = {a.name: float(a.kappa) for a in controller.axes}
    return {"kappa": kap, "best": best, "kappa_axes": k_axes,
            "certified_contraction": {"none": float(certified_contraction(k0, J_check)),
                                      best: float(certified_contraction(kap[best], J_check)),
                                      "per_axis_worst": float(certified_contraction(max(k_axes.values()), J_check))},
            "certified_iterations": {"eps": eps, "none": certified_iterations(k0, eps),
                                     best: certified_iterations(kap[best], eps),
                                     "per_axis_worst": certified_iterations(max(k_axes.values()), eps)},
            "J_check": int(J_check)}


def _f_int(fp, Z):
    """Line 1 before saturation (for the count of saturated entries of f)."""
    prod = fp.Phi_int[None, :, :] * np.asarray(Z, np.int64)[:, None, :]
    return round_shift(round_shift(prod, fp.sh_Phi).sum(axis=2), fp.guard)


#: Measured here (shared machine, fgm_study with 5 word sizes): per FGM iteration and sampled QP,
#: about 1.1 kB of results and 0.1 ms for two gammas; per gamma rounded up:
_STUDY_BYTES = 700
_STUDY_SECONDS = 8e-5


def _check_study_budget(model, horizon, iterations, n_states, window_s, n_gammas, n_words):
    """Refuse --iterations/--states/--horizon/--window whose study would not fit the budget."""
    check_controller_budget(model, horizon)
    check_samples(max(0.03, float(window_s)), model.Ts_s, "--window")
    work = float(iterations) * float(n_states) * n_gammas * max(1, n_words) / 5
    check_budget(_STUDY_BYTES * work, _STUDY_SECONDS * work,
                 f"--iterations {iterations} x --states {n_states} x {n_gammas} gamma(s)")


#: The gamma panels of ``afmscan fgm-study`` per weighting (the inverse-optimal ones hold the
#: default tuning's 1500 and the "paper-contrast" 30).
DEFAULT_STUDY_GAMMAS = {"output": (0.06, 1.0), "inverse-optimal": (30.0, 1500.0, 5000.0)}


def fgm_study(model, weighting="inverse-optimal", gammas=None, horizon=None, word_sizes=(16, 20, 24, 28, 32),
              iterations=100,
              zeta=0.7, freq_scale=1.5, input_state_weight=0.0, amplitude_m=5e-6, n_states=25, window_s=0.01,
              start="warm", scaling="steady-state", precond="none", J_check=20, tol=1e-3, hardware=None, seed=0):
    """``afmscan fgm-study``: the paper's Fig. 4 for each ``R = gamma I``, and the FPGA budget.

    For every gamma: the controller (N = ``horizon``, the weighting's ``Q``), the QPs of a
    closed-loop step with the exact QP (:func:`trajectory_qps`), the error of float and
    fixed-point Algorithm 1 against iterations (:func:`fgm_accuracy`) and the conditioning
    (:func:`conditioning_report`); then the hardware budget of the last controller at each
    word size (:func:`afmscan.export.hardware_budget.budget_for_controller`).

    Parameters
    ----------
    gammas : sequence of float, optional
        Default :data:`DEFAULT_STUDY_GAMMAS` of the weighting.
    horizon : int, optional
        Default: the default tuning's (:class:`~afmscan.control.MPCConfig`).
    hardware : HardwareConfig, optional
        Its sample period is set to the model's.

    Returns
    -------
    dict
        ``weighting``, ``horizon``, ``word_sizes``, ``panels`` (one per gamma), ``hardware``
        (per word size) and ``bits_needed`` (per gamma).
    """
    Ws = [int(w) for w in word_sizes]
    if not Ws or any(not 2 <= w <= 32 for w in Ws):
        raise InputError("word sizes must be between 2 and 32 bits")
    if iterations < 1 or not 1 <= J_check <= iterations:
        raise InputError("need --iterations >= --j-check >= 1")
    check_choice("weighting", weighting, DEFAULT_STUDY_GAMMAS)
    horizon = MPCConfig().horizon if horizon is None else int(horizon)
    if n_states < 1 or horizon < 1:
        raise InputError("--states and --horizon must be positive")
    if gammas is None:
        gammas = list(DEFAULT_STUDY_GAMMAS[weighting])
    _check_study_budget(model, horizon, iterations, n_states, window_s, len(gammas), len(Ws))
    hw = replace(hardware or HardwareConfig(), sample_period_s=model.Ts_s)
    truth = truth_plant(model)
    inv = inverse_design(model, weighting, zeta, freq_scale)
    out = {"weighting": weighting, "horizon": horizon, "word_sizes": Ws, "panels": []}
    ctrl = None
    for g in gammas:
        cfg = MPCConfig(horizon=horizon, weighting="output", gamma=g, J_max=J_check)
        if weighting == "output":
            ctrl = design_controller(model, cfg)
        else:
            Qs, Rs = axis_state_weights(model, weighting, g, inv, input_state_weight)
            ctrl = design_controller_with_weights(model, Qs, Rs, cfg)
        qps = trajectory_qps(ctrl, truth, amplitude_m, max(0.03, window_s), seed, n_states, window_s)
        r = fgm_accuracy(qps, Ws, iterations, start, scaling, ctrl, J_check, tol, precond=precond)
        r.update(N=horizon, gamma=g, conditioning=conditioning_report(ctrl, J_check, tol))
        out["panels"].append(r)
    out["hardware"] = {str(w): budget_for_controller(ctrl, w, J_check, hw) for w in sorted(set(Ws) | {18, 32})}
    out["bits_needed"] = {f"{p['gamma']:g}": p["bits_needed"] for p in out["panels"]}
    return out
