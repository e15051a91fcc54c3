"""Run the closed loop for N_SAMPLES samples (compiled kernel, cached) - for instruction counts:
valgrind --tool=callgrind runs of two lengths; (I2 - I1) / (n2 - n1) = instructions per sample.
PYTHONPATH=src python research/loop_icount.py N:gamma:J kind n_samples"""
import sys
import numpy as np
from afmscan.control import MPCConfig, design_controller
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant
from afmscan.sim.closed_loop import run_arrays
from afmscan.sim.packing import initial_state, pack_loop
from afmscan.bench.control_bench import random_step_setpoints

spec, kind, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
model = npxy100a(); truth = truth_plant(model)
N, g, J = spec.split(":")
c = design_controller(model, MPCConfig(horizon=int(N), gamma=float(g), J_max=int(J)))
r_V = random_step_setpoints(model, n_steps=max(1, n // 250), dwell_s=250 * model.Ts_s, seed=0)[:n] / model.sensor_m_per_V
drift, noise = truth.disturbances(len(r_V), np.random.default_rng(0))
arrays = pack_loop(c, truth, kind)
state = initial_state(arrays)
run_arrays(arrays, state, r_V[:10], drift[:10], noise[:10])
if n > 10:
    run_arrays(arrays, state, r_V[10:n], drift[10:n], noise[10:n])
