"""Issue 27 (adaptive at 5 % on sapphire): does the pilot's activity predict held-out data?

    python research/adaptive34/split_diag.py FRACTION MAPS...

The samples of the first k rounds of the adaptive scan are split by μ-path (even / odd visit
index). (1) split-half: correlation of the activity maps of the two halves; (2) held-out: the
activity of one half's estimate at the other half's samples against the slope measured along
those μ-paths (Gaussian derivative of the profile at the activity's scale), averaged both ways.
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


def path_slope(v, c, t, sigma_px=2.0):
    out = np.zeros_like(v)
    for u in np.unique(t):
        i = np.flatnonzero(t == u)
        o = np.argsort(c[i])
        i = i[o]
        step = max(np.median(np.diff(c[i])) if len(i) > 1 else 1.0, 1e-6)
        out[i] = np.abs(ndimage.gaussian_filter1d(v[i], sigma_px / step, order=1, mode="nearest")) / step
    return out


for im in [im for im in images if im["name"] in maps]:
    name, z = im["name"], im["z"]
    s = ab.case_seed(name, 512, f"{frac:.6f}", 0)
    plan, res = simulate_adaptive_scan(z, 5e-6, stage.ctrl, stage.truth, stage.timing, "mpc", s, frac, 500e-9)
    S = res.samples
    gt = ndimage.gaussian_gradient_magnitude(z, 2.0, mode="nearest")
    for k in (1, 2, 3):
        sel = S["round"] < k
        v, r, c, t = S["height_m"][sel], S["row"][sel], S["col"][sel], S["target"][sel]
        half = t % 2 == 0
        gs, hs = [], []
        for h in (half, ~half):
            est = fast_estimate(v[h], r[h], c[h], z.shape, "tps", 2, 1e-4)
            gs.append(ndimage.gaussian_gradient_magnitude(est, 2.0, mode="nearest"))
        split = np.corrcoef(gs[0].ravel(), gs[1].ravel())[0, 1]
        for a, b in ((0, 1), (1, 0)):
            hb = half if b == 0 else ~half
            slope = path_slope(v[hb], c[hb], t[hb])
            ga = gs[a][np.clip(np.rint(r[hb]).astype(int), 0, 511), np.clip(np.rint(c[hb]).astype(int), 0, 511)]
            hs.append(np.corrcoef(ga, slope)[0, 1])
        gtrue = gt[np.clip(np.rint(r).astype(int), 0, 511), np.clip(np.rint(c).astype(int), 0, 511)]
        print(f"{name:14s} {image_set(name):11s} rounds<{k} split-half {split:+.3f} held-out {np.mean(hs):+.3f} "
              f"({hs[0]:+.3f}, {hs[1]:+.3f})  [true g vs measured slope {np.corrcoef(gtrue, path_slope(v, c, t))[0, 1]:+.3f}]",
              flush=True)
