"""Closed-loop sample time, several block sizes in one process (median of blocks), MPC and linear.
PYTHONPATH=src python research/loop_time2.py [N:gamma:J]"""
import sys, time
import numpy as np
from afmscan.control import MPCConfig, design_controller
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant
from afmscan.sim.closed_loop import run_arrays
from afmscan.sim.packing import initial_state, pack_loop
from afmscan.bench.control_bench import random_step_setpoints

model = npxy100a(); truth = truth_plant(model)
spec = sys.argv[1] if len(sys.argv) > 1 else "4:1500:20"
N, g, J = spec.split(":")
c = design_controller(model, MPCConfig(horizon=int(N), gamma=float(g), J_max=int(J)))
total = 200000
r_V = random_step_setpoints(model, n_steps=total // 250, dwell_s=250 * model.Ts_s, seed=0) / model.sensor_m_per_V
drift, noise = truth.disturbances(len(r_V), np.random.default_rng(0))
for rep in range(2):
    for kind in ("mpc", "linear"):
        arrays = pack_loop(c, truth, kind)
        for block in (250, 1000, 4000, 20000):
            state = initial_state(arrays)
            run_arrays(arrays, state.copy(), r_V[:block], drift[:block], noise[:block])
            ts = []
            for b in range(min(40, total // block)):
                sl = slice(b * block, (b + 1) * block)
                t0 = time.perf_counter()
                run_arrays(arrays, state, r_V[sl], drift[sl], noise[sl])
                ts.append((time.perf_counter() - t0) / block)
            print(f"{spec} {kind:6s} block {block:6d}: median {np.median(ts)*1e6:.3f} us  min {np.min(ts)*1e6:.3f}", flush=True)
