"""Cost of the preview in the closed-loop kernel: wall time per sample with and without it, the
same run interleaved (ratio against the peer; the machine is shared).

    python research/preview_cost.py [--samples 400000] [--repeats 5]
"""
import argparse
import time

import numpy as np

from afmscan.control import design_controller
from afmscan.sim.closed_loop import run_arrays
from afmscan.sim.packing import initial_state, pack_loop
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant

ap = argparse.ArgumentParser()
ap.add_argument("--samples", type=int, default=400_000)
ap.add_argument("--repeats", type=int, default=5)
a = ap.parse_args()
model = npxy100a()
ctrl, truth = design_controller(model), truth_plant(model)
n = a.samples
k = np.arange(n)
r = np.column_stack([1e-3 * np.sin(2 * np.pi * k / 5000), 1e-3 * np.cos(2 * np.pi * k / 7000)])
z = np.zeros((n, 2))
for kind in ("mpc", "linear"):
    arrays = pack_loop(ctrl, truth, kind)
    best = {}
    for rep in range(a.repeats + 1):                  # the first round compiles
        for pv in (False, True):
            st = initial_state(arrays)
            t0 = time.perf_counter()
            run_arrays(arrays, st, r, z, z, preview=pv)
            dt = (time.perf_counter() - t0) / n
            if rep:
                best[pv] = min(best.get(pv, np.inf), dt)
    print(f"{kind}: {best[False] * 1e9:.0f} ns/sample without preview, {best[True] * 1e9:.0f} with: "
          f"ratio {best[True] / best[False]:.3f} (best of {a.repeats})")
