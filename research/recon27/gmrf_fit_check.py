"""Issue 27: gmrf's chosen hyper-parameters, likelihood evaluations, σ calibration and time at
512² on the gmrf_timing cases (prior draw, range 24 px, 10 % random pixels or 51 px μ-paths,
noise 10 % of the field's std), best of 3.

    python research/recon27/gmrf_fit_check.py [random|mupath ...]
"""
import sys
import time

import numpy as np

from afmscan.plan.patterns import mupaths, random_pixels
from afmscan.recon.gmrf import gmrf, range_to_kappa, sample_prior

shape = (512, 512)
z = sample_prior(shape, range_to_kappa(24), 1.0, seed=5)
for kind in sys.argv[1:] or ["random", "mupath"]:
    mask = random_pixels(shape, 0.1, seed=1) if kind == "random" else mupaths(shape, 0.1, 51, seed=1)[0]
    r, c = np.nonzero(mask)
    y = z[r, c] + np.random.default_rng(2).normal(scale=0.1 * z.std(), size=r.size)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        x, info = gmrf(y, r.astype(float), c.astype(float), shape, return_info=True)
        best = min(best, time.perf_counter() - t0)
    e = np.abs(x - z)[~mask]
    s = info["uncertainty_m"][~mask]
    print(f"{kind}: range {info['range_px']:.4g} px, smoothing {info['smoothing']:.4g}, "
          f"{len(info['fit']['table'])} likelihood evaluations, sigma_n {info['sigma_n_m']:.4g}, "
          f"mean std {s.mean():.5g}, within 1 sigma {np.mean(e <= s):.4f}, 2 sigma {np.mean(e <= 2 * s):.4f}, "
          f"RMS {np.sqrt(np.mean(e ** 2)):.5g}, iterations {info['iterations']}, best of 3 {best:.2f} s",
          flush=True)
