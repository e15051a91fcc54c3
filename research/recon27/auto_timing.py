"""Issue 27: `auto`'s time at 512² (target <= 1 s on one core) on the shipped grating, 10 % μ-paths
(51 px) and random pixels, three warm repeats each.

    OMP_NUM_THREADS=1 python research/recon27/auto_timing.py
"""
import pathlib
import time

import numpy as np

from afmscan.io import read_specimen
from afmscan.plan.patterns import mupaths, random_pixels
from afmscan.recon.api import reconstruct

root = pathlib.Path(__file__).resolve().parents[2]
z = read_specimen(root / "samples" / "cs20ng_grating_5um.png").z_m
shape = z.shape
for kind in ("mupath", "random"):
    mask = random_pixels(shape, 0.1, seed=1) if kind == "random" else mupaths(shape, 0.1, 51, seed=1)[0]
    r, c = np.nonzero(mask)
    for rep in range(3):
        t0 = time.perf_counter()
        reconstruct(z[r, c], r.astype(float), c.astype(float), shape, method="auto")
        print(f"{kind} {rep}: {time.perf_counter() - t0:.3f} s", flush=True)
