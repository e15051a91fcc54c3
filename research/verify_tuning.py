"""Issue 13: re-measure the candidate tunings (accuracy on the 8 um step's own QPs, random steps,
30 um step; settling of 1 / 8 um; kappa; certificate).

PYTHONPATH=src python research/verify_tuning.py N:gamma:J [N:gamma:J ...]
"""
import sys
import numpy as np
from afmscan.control import MPCConfig, design_controller
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant
from afmscan.sim.qp_accuracy import step_qp_accuracy, qp_accuracy
from afmscan.studies.fgm_bounds import certified_iterations, certified_contraction
from afmscan.sim.qp_accuracy import simulate_exact
from afmscan.sim.closed_loop import simulate
from afmscan.sim.step import step_response, step_setpoints, step_report
from afmscan.bench.control_bench import random_step_setpoints

model = npxy100a(); truth = truth_plant(model)

def f(d):
    return f"{d['p50']:.2e}/{d['p99']:.2e}/{d['max']:.2e}" if d else "-"

for spec in sys.argv[1:]:
    parts = spec.split(":")
    N, g, J = int(parts[0]), float(parts[1]), int(parts[2])
    w = parts[3] if len(parts) > 3 else "inverse-optimal"
    c = design_controller(model, MPCConfig(horizon=N, weighting=w, gamma=g, J_max=J))
    k = c.kappa
    print(f"== {w} N={N} gamma={g:g} J={J}: kappa {k:.2f} (axes {[round(a.kappa,1) for a in c.axes]}), "
          f"c(k,J)={float(certified_contraction(k, J)):.3g}, Jcert(1e-2 worst)={certified_iterations(k, 1e-2/(2*np.sqrt(2*N)))}, "
          f"Jcert(1e-3)={certified_iterations(k, 1e-3)}", flush=True)
    for seed in (0,):
        s = step_qp_accuracy(c, truth, 8e-6, 0.03, seed)
        print(f"  8um 30ms seed {seed}: n {s['n_qp']} active {s['n_active']} err {f(s['error'])} gap {f(s['cost_gap'])} "
              f"err_act {f(s['error_active'])} first-move {s['max_first_move_error_V']:.2e} V", flush=True)
    r = random_step_setpoints(model, 10, 0.01, seed=1)
    run = simulate(c, truth, r, seed=0, log_qp=True)
    s, _ = qp_accuracy(c, run)
    print(f"  random steps (bench set): n {s['n_qp']} active {s['n_active']} err {f(s['error'])} gap {f(s['cost_gap'])} "
          f"err_act {f(s['error_active'])}", flush=True)
    s = step_qp_accuracy(c, truth, 30e-6, 0.06, 0)
    print(f"  30um 60ms: n {s['n_qp']} active {s['n_active']} err {f(s['error'])} gap {f(s['cost_gap'])} "
          f"err_act {f(s['error_active'])}", flush=True)
    for amp in (1e-6, 8e-6):
        fg = step_response(c, truth, amp, ("x", "y"), 0.03)
        ex = simulate_exact(c, truth, step_setpoints(model, amp, ("x", "y"), 0.03))
        rf, re_ = step_report(fg, c, amp, ("x", "y")), step_report(ex, c, amp, ("x", "y"))
        ms = lambda d: " / ".join("never" if v is None else f"{v*1e3:.2f}" for v in d.values())
        print(f"  {amp*1e6:g} um settle 1%: FGM {ms(rf['settle_time_s'])}  exact {ms(re_['settle_time_s'])}  "
              f"20nm FGM {ms(rf['settle_time_abs_s'])}; max|y_fgm-y_exact| {np.abs(fg.y_true_m-ex.y_true_m).max()/amp:.2e} of step", flush=True)
