"""Issue 27 (adaptive at 5 % on sapphire): is the pilot's activity distinguishable from noise?

    python research/adaptive34/noise_diag.py FRACTION MAPS...

Per map: the adaptive scan's samples (default rule), then for the data of the first k rounds
(k = 1, 2, 3): the along-path noise estimate, the estimate's gradient energy against that of
an estimate of noise alone at the same positions (share = 1 - ratio), and the correlation of the
activity with the distance to the data (an activity that only mirrors the sampling is an artefact).
"""
import sys

import numpy as np
from scipy import ndimage

from afmscan.bench import adaptive_bench as ab
from afmscan.bench.recon_bench import default_image_paths, discover_images, image_set, prepare_images
from afmscan.sim.adaptive_scan import fast_estimate, simulate_adaptive_scan

frac = float(sys.argv[1])
maps = sys.argv[2:]
images, _ = prepare_images(discover_images(default_image_paths()), [512])
stage = ab._Stage()
for im in [im for im in images if im["name"] in maps]:
    name, z = im["name"], im["z"]
    s = ab.case_seed(name, 512, f"{frac:.6f}", 0)
    plan, res = simulate_adaptive_scan(z, 5e-6, stage.ctrl, stage.truth, stage.timing, "mpc", s, frac, 500e-9)
    S = res.samples
    for k in (1, 2, 3):
        sel = S["round"] < k
        v, r, c, t = S["height_m"][sel], S["row"][sel], S["col"][sel], S["target"][sel]
        same = t[1:] == t[:-1]
        dv = np.diff(v)[same]
        sig_n = 1.4826 * np.median(np.abs(dv - np.median(dv))) / np.sqrt(2)
        est = fast_estimate(v, r, c, z.shape, "tps", 2, 1e-4)
        nz = np.random.default_rng(0).standard_normal(len(v)) * sig_n
        est_n = fast_estimate(nz, r, c, z.shape, "tps", 2, 1e-4)
        g = ndimage.gaussian_gradient_magnitude(est, 2.0, mode="nearest")
        gn = ndimage.gaussian_gradient_magnitude(est_n, 2.0, mode="nearest")
        m = np.zeros(z.shape, bool)
        m[np.rint(r).astype(int), np.rint(c).astype(int)] = True
        d = ndimage.distance_transform_edt(~m)
        gt = ndimage.gaussian_gradient_magnitude(z, 2.0, mode="nearest")
        print(f"{name:14s} {image_set(name):11s} rounds<{k} n={len(v):6d} sigma_n {sig_n * 1e12:7.2f} pm  map std "
              f"{z.std() * 1e12:8.1f} pm  share {1 - np.mean(gn ** 2) / np.mean(g ** 2):+.3f}  "
              f"corr(g,d) {np.corrcoef(g.ravel(), d.ravel())[0, 1]:+.3f}  corr(g,true g) {np.corrcoef(g.ravel(), gt.ravel())[0, 1]:+.3f}",
              flush=True)
