"""1 % settling of 1 and 8 um steps (both axes) at N = 4, J = 20, over gamma and seeds 0-4.
PYTHONPATH=src python research/gamma_scan.py"""
import numpy as np
from afmscan.control import MPCConfig, design_controller
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant
from afmscan.sim.step import step_response, step_report

model = npxy100a(); truth = truth_plant(model)
for g in (1000, 1100, 1200, 1300, 1500, 1700, 2000):
    c = design_controller(model, MPCConfig(horizon=4, gamma=g, J_max=20))
    out = []
    for amp in (1e-6, 8e-6):
        xs, ys = [], []
        for seed in range(5):
            rep = step_report(step_response(c, truth, amp, ("x", "y"), 0.03, seed=seed), c, amp, ("x", "y"))
            xs.append(rep["settle_time_s"]["x"] or np.nan); ys.append(rep["settle_time_s"]["y"] or np.nan)
        out.append(f"{amp*1e6:g} um x {np.median(xs)*1e3:.2f} [{np.min(xs)*1e3:.2f}-{np.max(xs)*1e3:.2f}] y {np.median(ys)*1e3:.2f} [{np.min(ys)*1e3:.2f}-{np.max(ys)*1e3:.2f}]")
    print(f"gamma {g:5d} kappa {c.kappa:5.1f}: " + ";  ".join(out), flush=True)
