"""Issue 27: gmrf's time at 512² (target <= 2 s) against tps, on a field drawn from its own prior
(range 24 px), 10 % samples (random pixels or 51 px μ-paths) with noise 10 % of the field's std.

    python research/recon27/gmrf_timing.py [random|mupath]
"""
import sys
import time

import numpy as np

from afmscan.plan.patterns import mupaths, random_pixels
from afmscan.recon.api import reconstruct
from afmscan.recon.gmrf import range_to_kappa, sample_prior

kind = sys.argv[1] if len(sys.argv) > 1 else "random"
shape = (512, 512)
z = sample_prior(shape, range_to_kappa(24), 1.0, seed=5)
mask = random_pixels(shape, 0.1, seed=1) if kind == "random" else mupaths(shape, 0.1, 51, seed=1)[0]
r, c = np.nonzero(mask)
y = z[r, c] + np.random.default_rng(2).normal(scale=0.1 * z.std(), size=r.size)
for method in ("tps", "gmrf", "gmrf"):              # gmrf twice: the second run is warm
    t0, c0 = time.perf_counter(), time.process_time()
    reconstruct(y, r.astype(float), c.astype(float), shape, method=method)
    print(f"{kind} {method}: {time.perf_counter() - t0:.2f} s wall, {time.process_time() - c0:.2f} s CPU", flush=True)
