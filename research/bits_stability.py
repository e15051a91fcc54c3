"""How stable is fgm_accuracy's bits_needed? Over seeds, amplitudes, QP counts, at several J_check.
PYTHONPATH=src python research/bits_stability.py N gamma J_check[,J_check...] [word sizes]"""
import sys
import numpy as np
from afmscan.control import MPCConfig, design_controller
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant
from afmscan.studies.fgm_accuracy import trajectory_qps, fgm_accuracy

N, g = int(sys.argv[1]), float(sys.argv[2])
Jcs = [int(x) for x in sys.argv[3].split(",")]
Ws = [int(x) for x in (sys.argv[4] if len(sys.argv) > 4 else "16,17,18,19,20,21,22,23,24,25,26,28,32").split(",")]
model = npxy100a(); truth = truth_plant(model)
c = design_controller(model, MPCConfig(horizon=N, gamma=g))
for Jc in Jcs:
    res = []
    for amp in (5e-6, 8e-6):
        for nq in (25, 50):
            for seed in range(5):
                qps = trajectory_qps(c, truth, amp, 0.03, seed, nq, 0.01)
                r = fgm_accuracy(qps, Ws, max(Jc, 20), controller=c, J_check=Jc)
                res.append(r["bits_needed"])
                fl = r["at_J_check"]["float"]
    print("  per (amplitude 5,8 um) x (25, 50 QPs) x seeds 0-4:", res)
    vals, cnt = np.unique([-1 if v is None else v for v in res], return_counts=True)
    print(f"N={N} gamma={g:g} J_check={Jc}: bits_needed over 20 runs: " + ", ".join(f"{v}: {c_}" for v, c_ in zip(vals, cnt))
          + f"; float error at J_check (last run) {fl:.2e} V, tol {r['tolerance_V']:.2e} V", flush=True)
