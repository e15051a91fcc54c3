"""Control benchmark: the cost of a closed-loop sample, and FGM against exact QP solvers.

Everything is measured in one run on this machine, so the ratios are what to read; the
absolute figures move with the machine and its load.

* ``closed_loop_sample_us``: wall time of one 40 us sample of the full loop (truth plant,
  estimator, error state, FGM J = 20 on both axes, amplifier), measured over blocks of
  ``block`` samples in one compiled call each, median and 99th percentile over blocks.
* Per-solve times on the *same* sequence of QPs, logged from a closed-loop run over a
  sequence of random steps (so that many QPs have active constraints), all for the paper's
  24-variable MIMO QP: the FGM inside one compiled loop (how the closed loop runs it), the
  FGM called once per QP from Python, DAQP (exact, dual active set), OSQP (set up once,
  warm started, default termination checks) and CVXPY (parametrised, Clarabel) on a subset.
* Each solver's largest relative error ``||U - U*|| / max(||U*||, du_max)`` against the exact
  optimum ``U*`` (DAQP; checked against CVXPY at tight tolerance).
"""

from __future__ import annotations

import time

import numpy as np

from ..control import MPCConfig, design_controller
from ..control._fgm_kernel import fgm_batch
from ..control.reference_solvers import OSQPBoxSolver, solve_daqp
from ..sim.closed_loop import run_arrays, simulate
from ..sim.packing import initial_state, pack_loop
from ..sim.qp_log import qp_log_arrays
from ..stage.truth import truth_plant

__all__ = ["random_step_setpoints", "bench_control"]


def random_step_setpoints(model, n_steps=10, dwell_s=0.01, max_m=8e-6, seed=0):
    """A sequence of random step targets (both axes), each held for ``dwell_s``."""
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


def _rel_err(U, U_star, du_max):
    return float(np.max(np.linalg.norm(U - U_star, axis=1) /
                        np.maximum(np.linalg.norm(U_star, axis=1), du_max)))


def bench_control(model, config=None, seed=0, block=1000, n_blocks=100, n_cvxpy=200, progress=None):
    """Run the control benchmark (see module docstring) and return its figures.

    Parameters
    ----------
    model : StageModel
    config : MPCConfig, optional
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
    m = model.n_inputs

    # 1. closed-loop sample cost
    say("closed loop: compiling and timing")
    r_m = random_step_setpoints(model, n_steps=max(1, block * n_blocks // 250), dwell_s=250 * model.Ts_s,
                                seed=seed)[: block * n_blocks]
    r_V = r_m / model.sensor_m_per_V
    drift, noise = truth.disturbances(len(r_V), np.random.default_rng(seed))
    result = {}
    for kind in ("mpc", "linear"):
        arrays = pack_loop(ctrl, truth, kind)
        state = initial_state(arrays)
        run_arrays(arrays, state.copy(), r_V[:block], drift[:block], noise[:block])   # compile
        times = []
        for b in range(n_blocks):
            sl = slice(b * block, (b + 1) * block)
            t0 = time.perf_counter()
            run_arrays(arrays, state, r_V[sl], drift[sl], noise[sl])
            times.append((time.perf_counter() - t0) / block)
        times = np.array(times) * 1e6
        key = "closed_loop_sample_us" if kind == "mpc" else "closed_loop_linear_sample_us"
        result[key] = float(np.median(times))
        result[key.replace("_us", "_p99_us")] = float(np.percentile(times, 99))
    result["real_time_factor"] = model.Ts_s * 1e6 / result["closed_loop_sample_us"]

    # 2. the QP sequence of a closed-loop run
    say("logging the QPs of a closed-loop run")
    r_q = random_step_setpoints(model, n_steps=10, dwell_s=0.01, seed=seed + 1)
    run = simulate(ctrl, truth, r_q, seed=seed, log_qp=True)
    qp = qp_log_arrays(ctrl, run)
    H, Phi, U0, U_loop = qp["H"], qp["Phi"], qp["U0"], qp["U"]
    n_qp = len(r_q)
    N = cfg.horizon
    q_all = qp["xi_e"] @ Phi.T
    du = model.du_max_V
    f = ctrl.axes[0].fgm
    Mf = np.eye(N * m) - H / f.L

    say("exact solutions (DAQP)")
    U_exact = np.array([solve_daqp(H, q, du) for q in q_all])
    t_daqp = _timed(lambda: [solve_daqp(H, q, du) for q in q_all], 3).min() / n_qp

    say("FGM")
    fgm_batch(Mf, f.inv_L, f.beta, q_all[:2], du, U0[:2], cfg.J_max, 0.0)       # compile
    U_fgm, _ = fgm_batch(Mf, f.inv_L, f.beta, q_all, du, U0, cfg.J_max, 0.0)
    t_fgm = _timed(lambda: fgm_batch(Mf, f.inv_L, f.beta, q_all, du, U0, cfg.J_max, 0.0), 20).min() / n_qp
    # per-axis blocks (as the closed loop runs them): two 12-variable solves
    blocks = []
    for k, a in enumerate(ctrl.axes):
        blocks.append((np.ascontiguousarray(a.fgm.M), np.ascontiguousarray(q_all[:, k::m]),
                       np.ascontiguousarray(U0[:, k::m])))

    def per_axis():
        return [fgm_batch(Mb, f.inv_L, f.beta, qb, du, Ub, cfg.J_max, 0.0) for Mb, qb, Ub in blocks]
    per_axis()
    t_fgm_axes = _timed(per_axis, 20).min() / n_qp
    U_axes = np.zeros_like(U_fgm)
    for k, (Ub, _) in enumerate(per_axis()):
        U_axes[:, k::m] = Ub

    def fgm_calls():
        for i in range(n_qp):
            fgm_batch(Mf, f.inv_L, f.beta, q_all[i:i + 1], du, U0[i:i + 1], cfg.J_max, 0.0)
    t_fgm_call = _timed(fgm_calls, 3).min() / n_qp

    say("OSQP (warm started)")
    osqp = OSQPBoxSolver(H, du)
    U_osqp = np.array([osqp.solve(q) for q in q_all])
    t_osqp = _timed(lambda: [osqp.solve(q) for q in q_all], 2).min() / n_qp

    say(f"CVXPY on {min(n_cvxpy, n_qp)} QPs")
    import cvxpy as cp

    n_cv = min(n_cvxpy, n_qp)
    pick = np.linspace(0, n_qp - 1, n_cv).astype(int)
    Uv = cp.Variable(N * m)
    qpar = cp.Parameter(N * m)
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(Uv, cp.psd_wrap(H)) + qpar @ Uv), [cp.abs(Uv) <= du])
    U_cvx = []
    t0 = time.perf_counter()
    for i in pick:
        qpar.value = q_all[i]
        prob.solve(solver="CLARABEL")
        U_cvx.append(np.array(Uv.value))
    t_cvx = (time.perf_counter() - t0) / n_cv

    active = np.any(np.abs(U_exact) >= du * (1 - 1e-9), axis=1)
    result.update({
        "n_qp": int(n_qp),
        "qp_size": int(N * m),
        "qp_active_fraction": float(active.mean()),
        "kappa": float(ctrl.kappa),
        "J_max": int(cfg.J_max),
        "fgm_solve_us": t_fgm * 1e6,
        "fgm_two_axis_blocks_solve_us": t_fgm_axes * 1e6,
        "fgm_python_call_us": t_fgm_call * 1e6,
        "daqp_solve_us": t_daqp * 1e6,
        "osqp_solve_us": t_osqp * 1e6,
        "cvxpy_solve_us": t_cvx * 1e6,
        "daqp_over_fgm": t_daqp / t_fgm,
        "daqp_over_fgm_blocks": t_daqp / t_fgm_axes,
        "daqp_over_fgm_python_call": t_daqp / t_fgm_call,
        "osqp_over_fgm": t_osqp / t_fgm,
        "cvxpy_over_fgm": t_cvx / t_fgm,
        "fgm_error_vs_exact": _rel_err(U_fgm, U_exact, du),
        "fgm_error_vs_exact_median": float(np.median(np.linalg.norm(U_fgm - U_exact, axis=1) /
                                                     np.maximum(np.linalg.norm(U_exact, axis=1), du))),
        "fgm_blocks_vs_mimo_max_abs": float(np.max(np.abs(U_axes - U_fgm))),
        "fgm_replay_vs_loop_max_abs": float(np.max(np.abs(U_fgm - U_loop))),
        "osqp_error_vs_exact": _rel_err(U_osqp, U_exact, du),
        "cvxpy_error_vs_exact": _rel_err(np.array(U_cvx), U_exact[pick], du),
    })
    result["targets"] = {
        "closed_loop_sample_le_2us": bool(result["closed_loop_sample_us"] <= 2.0),
        "fgm_ge_5x_faster_than_daqp": bool(result["daqp_over_fgm_blocks"] >= 5.0),
    }
    return result
