"""Control benchmark: the cost of a closed-loop sample, and the FGM against exact QP solvers
on the same QPs, with the FGM's accuracy beside its speed.

Everything is measured in one run on this machine, so the ratios are what to read; the
absolute figures move with the machine and its load.

* ``closed_loop``: wall time of one 40 us sample of the full loop (truth plant, estimator,
  error state, FGM on both axes, amplifier), over blocks of ``block`` samples in one
  compiled call each: median, 10th and 99th percentile over the blocks; the same loop
  with the saturated linear law beside it.
* Two QP sets, each the QPs a closed loop of the FGM itself logged (every sample, from the
  step on):

  ``step_8um``
      an 8 um step on both axes, 30 ms: the issue's target set (at the default tuning
      these QPs have no active bound: the constraints bind only from 8.57 um);
  ``random_steps``
      ten random targets within +-25 um, 10 ms each: steps up to 50 um, so that the
      slew bounds are active on the first moves of every step.

  On each set: the FGM's solution error and cost gap against DAQP
  (:mod:`afmscan.sim.qp_accuracy`: p50 / p99 / max, and on the active QPs), and the
  time per QP of the FGM (both axes, as the closed loop runs them, in one compiled call)
  against DAQP: the wall time of one call from Python (what this figure always was), and
  DAQP's own C timer, without Python's overhead, on the MIMO QP and on the two axis QPs,
  with the factorisation of ``H`` that its Python interface redoes on every call and
  without it (as a controller that factors ``H`` once would run it). The speed ratio is
  claimed only where the accuracy targets hold on the same QPs.
* OSQP (set up once, warm started) and CVXPY (parametrised, Clarabel) on the random-step set.
"""

from __future__ import annotations

import time

import numpy as np

from ..control import MPCConfig, design_controller
from ..control.fgm import fgm_solve_axes_batch
from ..control.reference_solvers import OSQPBoxSolver, solve_daqp
from ..sim.closed_loop import run_arrays, simulate
from ..sim.packing import initial_state, pack_loop
from ..sim.step import step_setpoints
from ..stage.truth import truth_plant
from ..sim.qp_accuracy import qp_accuracy

__all__ = ["random_step_setpoints", "bench_control", "TARGETS"]

#: The issue's targets (on the ``step_8um`` set and the closed-loop sample).
TARGETS = {"closed_loop_sample_us": 1.0, "p99_error": 1e-2, "p99_cost_gap": 1e-3, "daqp_over_fgm": 10.0}


def random_step_setpoints(model, n_steps=10, dwell_s=0.01, max_m=8e-6, seed=0):
    """A sequence of random step targets (both axes, uniform within ``+-max_m``), each held
    for ``dwell_s``."""
    rng = np.random.default_rng(seed)
    n = int(round(dwell_s / model.Ts_s))
    targets = rng.uniform(-max_m, max_m, (n_steps, model.n_inputs))
    return np.repeat(targets, n, axis=0)


def _timed(fn, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return np.array(out)


def _closed_loop(model, ctrl, truth, block, n_blocks, seed):
    r_m = random_step_setpoints(model, n_steps=max(1, block * n_blocks // 250), dwell_s=250 * model.Ts_s,
                                seed=seed)[: block * n_blocks]
    r_V = r_m / model.sensor_m_per_V
    drift, noise = truth.disturbances(len(r_V), np.random.default_rng(seed))
    out = {}
    for kind in ("mpc", "linear"):
        arrays = pack_loop(ctrl, truth, kind)
        state = initial_state(arrays)
        run_arrays(arrays, state.copy(), r_V[:block], drift[:block], noise[:block])   # compile / load
        times = []
        for b in range(n_blocks):
            sl = slice(b * block, (b + 1) * block)
            t0 = time.perf_counter()
            run_arrays(arrays, state, r_V[sl], drift[sl], noise[sl])
            times.append((time.perf_counter() - t0) / block)
        t = np.array(times) * 1e6
        out[kind] = {"median_us": float(np.median(t)), "p10_us": float(np.percentile(t, 10)),
                     "p99_us": float(np.percentile(t, 99))}
    out["block_samples"] = int(block)
    out["n_blocks"] = int(n_blocks)
    out["real_time_factor"] = model.Ts_s * 1e6 / out["mpc"]["median_us"]
    return out


def _qp_set(ctrl, truth, setpoints_m, seed, say, name):
    """Accuracy and per-QP times of the FGM and DAQP on the QPs of one closed-loop run."""
    model = ctrl.model
    m = len(ctrl.axes)
    N = ctrl.config.horizon
    J = ctrl.config.J_max
    du = model.du_max_V
    say(f"{name}: logging the closed loop's QPs, exact solutions (DAQP)")
    run = simulate(ctrl, truth, setpoints_m, seed=seed, log_qp=True)
    acc, arr = qp_accuracy(ctrl, run)
    H, q_all, U0, U_loop = arr["H"], arr["q"], arr["U0"], arr["U"]
    n_qp = len(q_all)
    # per axis, the way the closed loop holds them: (n_qp, m, N)
    q_axes = np.ascontiguousarray(np.stack([q_all[:, k::m] for k in range(m)], axis=1))
    U0_axes = np.ascontiguousarray(np.stack([U0[:, k::m] for k in range(m)], axis=1))
    datas = [a.fgm for a in ctrl.axes]

    say(f"{name}: FGM")
    fgm_solve_axes_batch(datas, q_axes[:2], du, U0_axes[:2], J)                   # compile / load
    U_axes = fgm_solve_axes_batch(datas, q_axes, du, U0_axes, J)
    t_fgm = _timed(lambda: fgm_solve_axes_batch(datas, q_axes, du, U0_axes, J), 20)
    U_fgm = np.zeros_like(U_loop)
    for k in range(m):
        U_fgm[:, k::m] = U_axes[:, k]

    say(f"{name}: DAQP")
    Hc = np.array(H, order="C")
    blocks = [np.array(a.H, order="C") for a in ctrl.axes]
    c_mimo, c_axes, s_mimo, s_axes, iters = [], [], [], [], []
    for i in range(n_qp):
        _, info = solve_daqp(Hc, q_all[i], du, return_info=True)
        c_mimo.append(info["solve_time"] + info["setup_time"])
        s_mimo.append(info["solve_time"])
        iters.append(info["iterations"])
        tot = sol = 0.0
        for k, Hb in enumerate(blocks):
            _, info = solve_daqp(Hb, q_axes[i, k], du, return_info=True)
            tot += info["solve_time"] + info["setup_time"]
            sol += info["solve_time"]
        c_axes.append(tot)
        s_axes.append(sol)
    t_py = _timed(lambda: [solve_daqp(Hc, q, du) for q in q_all], 3)
    fgm_us = float(t_fgm.min() / n_qp * 1e6)
    med = lambda x: float(np.median(x) * 1e6)  # noqa: E731
    daqp = {"python_call_us": float(t_py.min() / n_qp * 1e6),
            "mimo_setup_solve_us": med(c_mimo), "axes_setup_solve_us": med(c_axes),
            "mimo_solve_us": med(s_mimo), "axes_solve_us": med(s_axes),
            "iterations_median": float(np.median(iters)), "iterations_max": int(np.max(iters))}
    ok = acc["error"]["p99"] <= TARGETS["p99_error"] and acc["cost_gap"]["p99"] <= TARGETS["p99_cost_gap"]
    return {
        "n_qp": int(n_qp), "qp_size": int(N * m), "n_active": acc["n_active"],
        "accuracy": {k: acc[k] for k in ("error", "cost_gap", "error_active", "cost_gap_active",
                                         "max_move_error_V", "max_first_move_error_V")},
        "accuracy_targets_met": bool(ok),
        "fgm_us": fgm_us, "daqp": daqp,
        # DAQP from Python per QP (the figure afmscan always quoted), and on DAQP's own C timer:
        # with the factorisation of H it redoes on every call, and without it (H factored once)
        "daqp_python_over_fgm": daqp["python_call_us"] / fgm_us,
        "daqp_setup_solve_over_fgm": min(daqp["mimo_setup_solve_us"], daqp["axes_setup_solve_us"]) / fgm_us,
        "daqp_solve_over_fgm": min(daqp["mimo_solve_us"], daqp["axes_solve_us"]) / fgm_us,
        "fgm_replay_vs_loop_max_abs": float(np.max(np.abs(U_fgm - U_loop))),
    }, arr


def bench_control(model, config=None, seed=0, block=1000, n_blocks=100, n_cvxpy=200, progress=None):
    """Run the control benchmark (see module docstring) and return its figures.

    Parameters
    ----------
    model : StageModel
    config : MPCConfig, optional
        Default: the library's default tuning.
    seed : int
    block, n_blocks : int
        Closed-loop samples per timed block and number of blocks.
    n_cvxpy : int
        Number of QPs solved with CVXPY (it is slow).
    progress : callable(str), optional
        Called with a short message as each part starts.

    Returns
    -------
    dict
    """
    say = progress or (lambda msg: None)
    cfg = config or MPCConfig()
    ctrl = design_controller(model, cfg)
    truth = truth_plant(model)
    du = model.du_max_V

    say("closed loop: compiling and timing")
    result = {"config": {"horizon": cfg.horizon, "weighting": cfg.weighting, "gamma": cfg.gamma,
                         "J_max": cfg.J_max, "warm_start": cfg.warm_start},
              "kappa": float(ctrl.kappa), "closed_loop": _closed_loop(model, ctrl, truth, block, n_blocks, seed)}

    sets = {}
    sets["step_8um"], _ = _qp_set(ctrl, truth, step_setpoints(model, 8e-6, model.axis_names, 0.03), seed, say,
                                  "8 um step")
    r_rand = random_step_setpoints(model, n_steps=10, dwell_s=0.01, max_m=25e-6, seed=seed + 1)
    sets["random_steps"], arr = _qp_set(ctrl, truth, r_rand, seed, say, "random steps")
    result["qp_sets"] = sets

    # other exact solvers on the random-step set
    H, q_all, U_exact = arr["H"], arr["q"], arr["U_star"]
    n_qp = len(q_all)

    def rel_err(U, Us):
        return float(np.max(np.linalg.norm(U - Us, axis=1) / np.maximum(np.linalg.norm(Us, axis=1), du)))

    say("OSQP (warm started)")
    osqp = OSQPBoxSolver(H, du)
    U_osqp = np.array([osqp.solve(q) for q in q_all])
    t_osqp = _timed(lambda: [osqp.solve(q) for q in q_all], 2).min() / n_qp
    say(f"CVXPY on {min(n_cvxpy, n_qp)} QPs")
    import cvxpy as cp  # cvxpy: ~1 s of import, only for its solver's timing

    n_cv = min(n_cvxpy, n_qp)
    pick = np.linspace(0, n_qp - 1, n_cv).astype(int)
    Uv = cp.Variable(H.shape[0])
    qpar = cp.Parameter(H.shape[0])
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(Uv, cp.psd_wrap(H)) + qpar @ Uv), [cp.abs(Uv) <= du])
    U_cvx = []
    t0 = time.perf_counter()
    for i in pick:
        qpar.value = q_all[i]
        prob.solve(solver="CLARABEL")
        U_cvx.append(np.array(Uv.value))
    t_cvx = (time.perf_counter() - t0) / n_cv
    result["other_solvers_random_steps"] = {
        "osqp_us": t_osqp * 1e6, "osqp_max_error": rel_err(U_osqp, U_exact),
        "cvxpy_us": t_cvx * 1e6, "cvxpy_max_error": rel_err(np.array(U_cvx), U_exact[pick]),
    }
    s8 = sets["step_8um"]
    result["targets"] = {
        "closed_loop_sample_le_1us": bool(result["closed_loop"]["mpc"]["median_us"] <= TARGETS["closed_loop_sample_us"]),
        "step_8um_p99_error_le_1e-2": bool(s8["accuracy"]["error"]["p99"] <= TARGETS["p99_error"]),
        "step_8um_p99_cost_gap_le_1e-3": bool(s8["accuracy"]["cost_gap"]["p99"] <= TARGETS["p99_cost_gap"]),
        # the speed ratio counts only at the accuracy targets, on the same QPs
        "fgm_ge_10x_faster_than_daqp_python_call_at_that_accuracy": bool(
            s8["accuracy_targets_met"] and s8["daqp_python_over_fgm"] >= TARGETS["daqp_over_fgm"]),
        "fgm_ge_10x_faster_than_daqp_own_timer_at_that_accuracy": bool(
            s8["accuracy_targets_met"] and s8["daqp_setup_solve_over_fgm"] >= TARGETS["daqp_over_fgm"]),
    }
    return result
