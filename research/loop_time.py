"""Closed-loop sample time (median over blocks) for several tunings, in one process, with the
linear law as the peer.  PYTHONPATH=src python research/loop_time.py N:gamma:J ..."""
import sys, time
import numpy as np
from afmscan.control import MPCConfig, design_controller
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant
from afmscan.sim.closed_loop import run_arrays
from afmscan.sim.packing import initial_state, pack_loop
from afmscan.bench.control_bench import random_step_setpoints

model = npxy100a(); truth = truth_plant(model)
import os
block, n_blocks = int(os.environ.get("BLOCK", 1000)), int(os.environ.get("NBLOCKS", 60))
r_m = random_step_setpoints(model, n_steps=block * n_blocks // 250, dwell_s=250 * model.Ts_s, seed=0)
r_V = r_m / model.sensor_m_per_V
drift, noise = truth.disturbances(len(r_V), np.random.default_rng(0))

def t_loop(ctrl, kind):
    arrays = pack_loop(ctrl, truth, kind)
    state = initial_state(arrays)
    run_arrays(arrays, state.copy(), r_V[:block], drift[:block], noise[:block])
    ts = []
    for b in range(n_blocks):
        sl = slice(b * block, (b + 1) * block)
        t0 = time.perf_counter()
        run_arrays(arrays, state, r_V[sl], drift[sl], noise[sl])
        ts.append((time.perf_counter() - t0) / block)
    return np.median(ts) * 1e6

for rep in range(3):
    out = []
    for spec in sys.argv[1:]:
        N, g, J = spec.split(":")
        c = design_controller(model, MPCConfig(horizon=int(N), gamma=float(g), J_max=int(J)))
        out.append(f"{spec} {t_loop(c, 'mpc'):.3f}")
    out.append(f"linear {t_loop(c, 'linear'):.3f}")
    print("  ".join(out), flush=True)
