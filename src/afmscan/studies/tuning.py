"""MPC tuning against implementability: the paper's Section V and Table I.

* :func:`axis_state_weights` gives the per-axis weights of a weighting, for
  :func:`afmscan.control.mpc.design_controller_with_weights` (e.g. the inverse-optimal ``Q``
  of eq. 8, :mod:`afmscan.control.inverse_optimal`).
* :func:`simulate_exact` runs the closed loop of :mod:`afmscan.sim._loop_numpy` (same truth
  plant, estimator, amplifier, error state) with the QP solved *exactly* by DAQP every
  sample: Table I's "quadprog with full precision arithmetic", valid whatever kappa(H).
* :func:`tune_case` is one row of Table I: kappa(H) (with and without the diagonal
  preconditioner of :mod:`afmscan.studies.fgm_bounds`) and the 1 % settling times per axis
  of a step with the exact QP and with the FGM at the paper's J_max = 20;
  :func:`tune_table` runs the sweep N x gamma through :mod:`afmscan._shared.sweeps`.

Weightings (``weighting``):

``"output"``
    ``Q = C_i'C_i`` per axis (no weight on delay register or input
    state), ``R = gamma``. Useful gamma about 0.03-10.
``"inverse-optimal"``
    The paper's eq. (8): ``Q = diag(Q_x, 0, Q_y, 0, 0, 0)`` from inverse optimal control
    with ``R_x = R_y = 1``, then ``R~ = gamma I``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .._shared.errors import InputError
from ..control.mpc import WEIGHTINGS, MPCConfig, axis_weights, design_controller_with_weights
from ..sim.qp_accuracy import qp_accuracy, simulate_exact
from ..control.controller_budget import check_controller_budget
from ..control.inverse_optimal import (inverse_optimal_design, mpc_state_weight, PoleTargets, require_feasible,
                                       sdp_code_digest)
from ..control.mpc import design_controller
from ..sim.sim_budget import check_samples, seconds_per_sample
from ..sim.step import step_report, step_response, step_setpoints
from ..stage.truth import truth_plant
from .fgm_bounds import precondition
from functools import partial
from .._shared.validate import check_choice

__all__ = ["DEFAULT_GAMMAS", "DEFAULT_HORIZONS", "axis_state_weights", "tune_case", "tune_cases", "tune_table",
           "inverse_design", "run_tune",
           "summarize_table"]

#: The gamma grid of ``afmscan tune`` per weighting; the inverse-optimal grid holds the default
#: tuning's 1500 and the 30 of the "paper-contrast" tuning (control.mpc.TUNINGS).
DEFAULT_GAMMAS = {"output": (0.03, 0.06, 0.1, 0.3, 1.0, 3.0, 10.0),
                  "inverse-optimal": (1.0, 30.0, 100.0, 1000.0, 1500.0, 2500.0, 5000.0, 10000.0)}
#: The horizons of ``afmscan tune``: the default tuning's 4, and the paper's 12 to 24.
DEFAULT_HORIZONS = (4, 8, 12, 24)


def axis_state_weights(model, weighting="output", gamma=1.0, inverse=None, input_state_weight=0.0):
    """Per-axis ``(Q, R)`` of the incremental form for a weighting kind (module docstring).

    ``inverse`` is the ``{axis: InverseOptimalResult}`` of
    :func:`afmscan.control.inverse_optimal.inverse_optimal_design` (needed for
    ``weighting="inverse-optimal"``; must be feasible). ``input_state_weight`` is the weight of the
    input state ``xi_u`` in eq. (8): ``0`` (default, the paper's literal eq. 8), a number,
    or ``"R"`` for the inverse problem's ``R_i`` (see
    :func:`~afmscan.control.inverse_optimal.mpc_state_weight`).
    """
    check_choice("weighting", weighting, WEIGHTINGS)
    if not gamma > 0:
        raise InputError("gamma (R = gamma I) must be positive")
    Qs, Rs = [], []
    for a in model.axes:
        if weighting == "output":
            Q, _ = axis_weights(a, MPCConfig(weighting="output", gamma=gamma))
        else:
            if inverse is None:
                raise InputError("the inverse-optimal weighting needs the inverse optimal design")
            require_feasible({a.name: inverse[a.name]})
            r = inverse[a.name]
            wu = r.R if input_state_weight == "R" else float(input_state_weight)
            Q = mpc_state_weight(a, r.Q, wu)
        Qs.append(Q)
        Rs.append(float(gamma))
    return Qs, Rs


# --------------------------------------------------------------------------------------
# Table I

def _report(result, controller, amplitude_m, axes):
    rep = step_report(result, controller, amplitude_m, axes)
    ok = {a: rep["settle_time_s"][a] is not None and rep["stable_per_axis"][a] for a in axes}
    return {"settle_time_s": rep["settle_time_s"], "stable": rep["stable_per_axis"],
            "settled": ok, "overshoot": rep["overshoot"],
            "constraint_active_fraction": rep["constraint_active_fraction"]}


def tune_case(model, truth, params, Q_axes=None):
    """One row of Table I.

    Parameters
    ----------
    model, truth : StageModel, TruthPlant
    params : dict
        ``N``, ``gamma``, ``weighting`` (weighting kind), ``amplitude_m``, ``duration_s``, ``seed``,
        ``J_max`` (the FGM run beside the exact one, default 20), ``reference``
        (``"daqp"``: exact closed loop; ``"fgm"``: numba loop with ``J_ref`` iterations),
        ``J_ref`` (default 1000), ``precondition`` (default ``"sdp"``).
    Q_axes : list of ndarray, optional
        Per-axis incremental-state weights (needed for ``weighting = "inverse-optimal"``).

    Returns
    -------
    dict
        ``N``, ``gamma``, ``weighting``, ``kappa`` (MIMO Hessian), ``kappa_axes``,
        ``kappa_preconditioned``, ``settle_time_s`` {axis: s or None} with the exact QP,
        ``settled``, ``stable``, ``overshoot``, ``fgm`` (the same at J_max, with the solution
        error and cost gap of the FGM's QPs against DAQP, :mod:`afmscan.sim.qp_accuracy`,
        and ``converged``: p99 error <= 1e-2 and p99 cost gap <= 1e-3), ``status``.
    """
    N = int(params["N"])
    gamma = float(params["gamma"])
    weighting = params.get("weighting", "output")
    amp = float(params.get("amplitude_m", 5e-6))
    dur = float(params.get("duration_s", 0.03))
    seed = int(params.get("seed", 0))
    J_max = int(params.get("J_max", 20))
    axes = tuple(model.axis_names)
    row = {"N": N, "gamma": gamma, "weighting": weighting, "amplitude_m": amp, "duration_s": dur, "J_max": J_max}
    cfg = MPCConfig(horizon=N, weighting="output", gamma=gamma, J_max=J_max)
    try:
        if weighting == "output":
            ctrl = design_controller(model, cfg)
        else:
            if Q_axes is None:
                raise InputError("the inverse-optimal weighting needs Q_axes")
            ctrl = design_controller_with_weights(model, Q_axes, [gamma] * len(axes), cfg)
    except InputError as exc:
        row.update(status=f"design failed: {exc}", kappa=None, settle_time_s={a: None for a in axes},
                   settled={a: False for a in axes}, stable={a: False for a in axes})
        return row
    H, _, _ = ctrl.mimo_qp()
    row["kappa"] = float(ctrl.kappa)
    row["kappa_axes"] = {a.name: float(a.kappa) for a in ctrl.axes}
    row["L"] = float(ctrl.axes[0].fgm.L)
    row["mu"] = float(ctrl.axes[0].fgm.mu)
    m_ = len(axes)
    pre = precondition(H, params.get("precondition", "sdp"), [np.arange(N) * m_ + k for k in range(m_)])
    row["kappa_preconditioned"] = float(pre.kappa_after)
    row["precondition"] = pre.method
    reference = params.get("reference", "daqp")
    if reference == "daqp":
        exact = simulate_exact(ctrl, truth, step_setpoints(model, amp, axes, dur), seed=seed)
        row["reference"] = "daqp"
    elif reference == "fgm":
        J_ref = int(params.get("J_ref", 1000))
        cref = replace(ctrl, config=replace(cfg, J_max=J_ref))
        exact = step_response(cref, truth, amp, axes, dur, seed=seed)
        row["reference"] = f"fgm J={J_ref}"
    else:
        raise InputError(f"unknown reference solver {reference!r}; use 'daqp' or 'fgm'")
    row.update(_report(exact, ctrl, amp, axes))
    fg = step_response(ctrl, truth, amp, axes, dur, seed=seed, log_qp=True)
    row["fgm"] = _report(fg, ctrl, amp, axes)
    # Section V's rule: do J_max iterations solve the QPs this loop poses?

    acc, _ = qp_accuracy(ctrl, fg)
    row["fgm"]["qp_error"] = acc["error"]
    row["fgm"]["qp_cost_gap"] = acc["cost_gap"]
    row["fgm"]["qp_n_active"] = acc["n_active"]
    row["fgm"]["converged"] = bool(acc["error"]["p99"] <= 1e-2 and acc["cost_gap"]["p99"] <= 1e-3)
    row["status"] = "ok" if all(row["settled"].values()) else "not settled"
    return row


def tune_cases(horizons, gammas, weighting="output", amplitude_m=5e-6, duration_s=0.03, seed=0, J_max=20,
               reference="daqp", precondition="sdp"):
    """The parameter dicts of the sweep ``horizons x gammas`` (one per Table I row)."""
    hs = [int(n) for n in horizons]
    gs = [float(g) for g in gammas]
    if not hs or not gs:
        raise InputError("give at least one horizon and one weight")
    if any(n < 1 for n in hs):
        raise InputError("horizons must be positive integers")
    if any(not g > 0 for g in gs):
        raise InputError("weights gamma must be positive")
    check_choice("weighting", weighting, WEIGHTINGS)
    return [{"N": n, "gamma": g, "weighting": weighting, "amplitude_m": float(amplitude_m), "duration_s": float(duration_s),
             "seed": int(seed), "J_max": int(J_max), "reference": reference, "precondition": precondition}
            for n in hs for g in gs]


def _tune_worker(params, model, truth, Q_axes):
    return tune_case(model, truth, params, Q_axes)


def tune_table(model, truth, horizons, gammas, weighting="output", inverse=None, runner=None,
               input_state_weight=0.0, **kw):
    """Table I: run :func:`tune_case` over ``horizons x gammas``.

    Parameters
    ----------
    inverse : dict, optional
        Inverse optimal design (``weighting = "inverse-optimal"``).
    input_state_weight : "R" or float
        Weight of the input state in eq. (8) (:func:`axis_state_weights`).
    runner : callable, optional
        ``runner(fn, cases, key_fn) -> list of results`` (e.g. a
        :class:`afmscan._shared.sweeps.SweepRunner`); default: in-process, in order.
    **kw
        Passed to :func:`tune_cases`.

    Returns
    -------
    dict
        ``rows`` (Table I), ``weighting``, ``summary`` (:func:`summarize_table`).
    """
    cases = tune_cases(horizons, gammas, weighting, **kw)
    Q_axes = None
    if weighting == "inverse-optimal":
        Q_axes, _ = axis_state_weights(model, weighting, 1.0, inverse, input_state_weight)
    # the cache key takes the weights by what defines them, not by the SDP's answer (which differs
    # by the solver's ~1e-6 from one machine to another): the gains they make optimal (rounded,
    # cache.quantize) and the code that poses the SDPs
    if Q_axes is None:
        fp = model.fingerprint_with(truth, [weighting])
    else:
        fp = model.fingerprint_with(truth, [weighting, repr(input_state_weight), sdp_code_digest(),
                                              *(np.asarray(inverse[a.name].K, float) for a in model.axes)])
    fn = partial(_tune_worker, model=model, truth=truth, Q_axes=Q_axes)
    if runner is None:
        rows = [fn(c) for c in cases]
    else:
        rows = runner(fn, cases, key_extra={"model": fp, "kind": "tune-case", "version": 3})
    return {"weighting": weighting, "model_fingerprint": fp, "rows": rows, "summary": summarize_table(rows)}


def summarize_table(rows):
    """Trends of Table I: kappa against N and gamma; the gamma range where settling is fastest."""
    ok = [r for r in rows if r.get("kappa") is not None]
    out = {}
    Ns = sorted({r["N"] for r in ok})
    gs = sorted({r["gamma"] for r in ok})
    k = {(r["N"], r["gamma"]): r["kappa"] for r in ok}
    out["kappa_increases_with_N"] = all(k[(a, g)] < k[(b, g)] for g in gs for a, b in zip(Ns, Ns[1:])
                                        if (a, g) in k and (b, g) in k)
    out["kappa_decreases_with_gamma"] = all(k[(n, a)] > k[(n, b)] for n in Ns for a, b in zip(gs, gs[1:])
                                            if (n, a) in k and (n, b) in k)
    best = {}
    for n in Ns:
        cand = []
        for r in ok:
            if r["N"] != n or not all(r["settled"].values()):
                continue
            cand.append((max(r["settle_time_s"].values()), r["gamma"]))
        if cand:
            tmin = min(c[0] for c in cand)
            near = sorted(g for t, g in cand if t <= tmin * 1.05 + 1e-12)
            best[str(n)] = {"fastest_settle_s": tmin, "gamma_range": [near[0], near[-1]]}
    out["fastest"] = best
    return out


def inverse_design(model, weighting, zeta=0.7, freq_scale=1.5):
    """The inverse-optimal design of every axis for ``weighting="inverse-optimal"`` (else None).

    Raises
    ------
    InputError
        When some axis has no inverse-optimal solution for these pole targets.
    """
    if weighting != "inverse-optimal":
        return None

    return require_feasible(inverse_optimal_design(model, PoleTargets(zeta=zeta, freq_scale=freq_scale)))


def run_tune(model, horizons=None, gammas=None, weighting="inverse-optimal", zeta=0.7, freq_scale=1.5,
             input_state_weight=0.0, runner=None, **kw):
    """``afmscan tune``: Table I for a weighting, with its inverse-optimal design summarised.

    Parameters
    ----------
    model : StageModel
    horizons, gammas : sequences
        Default :data:`DEFAULT_HORIZONS` and :data:`DEFAULT_GAMMAS` of the weighting.
    zeta, freq_scale : float
        Pole targets of the inverse-optimal design (:class:`~afmscan.control.inverse_optimal.PoleTargets`).
    input_state_weight : "R" or float
    runner : SweepRunner, optional
    **kw
        Passed to :func:`tune_cases` (``amplitude_m``, ``duration_s``, ``J_max``, ...).

    Returns
    -------
    dict
        :func:`tune_table`'s result, plus ``inverse_optimal`` and (with a runner) ``cache``.
    """
    check_choice("weighting", weighting, WEIGHTINGS)

    horizons = list(DEFAULT_HORIZONS) if horizons is None else list(horizons)
    gammas = list(DEFAULT_GAMMAS[weighting]) if gammas is None else list(gammas)
    for n in horizons:                   # every option that sizes the work, before any case runs
        check_controller_budget(model, n)
    worst = MPCConfig(horizon=max(int(n) for n in horizons), J_max=int(kw.get("J_max", 20)))
    check_samples(kw.get("duration_s", 0.03), model.Ts_s, "--duration", passes=2 * len(horizons) * len(gammas),
                  sample_seconds=seconds_per_sample(worst))
    truth = truth_plant(model)
    inv = inverse_design(model, weighting, zeta, freq_scale)
    res = tune_table(model, truth, horizons, gammas, weighting, inv, runner,
                     input_state_weight=input_state_weight, **kw)
    if runner is not None:
        res["cache"] = runner.last_stats
    if inv is not None:
        res["inverse_optimal"] = {k: v.summary(model.Ts_s) for k, v in inv.items()}
        res["inverse_optimal"]["targets"] = {"zeta": zeta, "freq_scale": freq_scale,
                                             "input_state_weight": input_state_weight}
    return res
