"""Issue 27, continuous paths on the drifting instrument: what is left of the 10 % -> 20 % fall once
auto holds a trace out in chunks is the z drift (a random walk of 0.7 nm/sqrt(s) on npxy100a-2019)
over a path twice as long. A prototype correction, NOT in the library: the drift as a piecewise-linear
function of time (knots every 0.25 s) fitted to the height differences of samples from different
passes less than a chunk length (about a pitch) apart (Tukey-weighted IRLS, a random-walk
smoothness term, mean zero), subtracted before plain DCT (bp). It helps where the pitch is well
below the features (20 %: +2.5-2.9 dB) and hurts where pairs across passes straddle the grating's
edges (10 %: the square spiral -8 dB), so it would need a gate before it could be a default. The gated
version is now in the library: afmscan.recon.path_drift (applied by imaging.run to continuous paths).

    python research/recon27/path_drift.py [--shape 256] [--patterns rosette,cycloid,spiral,square-spiral]
"""
import argparse

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import lsqr
from scipy.spatial import cKDTree

from afmscan.imaging.run import image_specimen
from afmscan.io import read_specimen
from afmscan.recon.api import reconstruct
from afmscan.recon.auto import trace_chunks
from afmscan.recon.metrics import image_metrics


def estimate_drift(h, r, c, t, knot_s=0.25, smooth=1.0, n_irls=6):
    n = len(h)
    _, R = trace_chunks(r, c)
    K = int(np.ceil((t.max() - t.min()) / knot_s)) + 1
    u = (t - t.min()) / knot_s
    k0 = np.clip(np.floor(u).astype(int), 0, K - 2)
    w1 = u - k0
    B = sparse.csr_matrix((np.r_[1 - w1, w1], (np.r_[np.arange(n), np.arange(n)], np.r_[k0, k0 + 1])),
                          shape=(n, K))
    pairs = cKDTree(np.column_stack([r, c])).query_pairs(max(1.5, R), output_type="ndarray")
    speed = np.median(np.hypot(np.diff(r), np.diff(c)) / np.maximum(np.diff(t), 1e-12))
    pairs = pairs[np.abs(t[pairs[:, 0]] - t[pairs[:, 1]]) > 4 * R / speed]      # different passes
    if len(pairs) > 8 * n:
        pairs = pairs[np.random.default_rng(0).choice(len(pairs), 8 * n, replace=False)]
    i, j = pairs.T
    A, y = B[i] - B[j], h[i] - h[j]
    D = sparse.diags([np.ones(K - 1), -np.ones(K - 1)], [0, 1], shape=(K - 1, K))
    G = sparse.csr_matrix(np.ones((1, K)) / K)
    wts, d = np.ones(len(y)), np.zeros(K)
    for it in range(n_irls):
        res = y - A @ d
        s = 1.4826 * np.median(np.abs(res - np.median(res))) + 1e-15
        if it:
            q = res / (4.685 * s)
            wts = np.where(np.abs(q) < 1, (1 - q * q) ** 2, 0.0)
        lam = smooth * np.sqrt(max(wts.sum(), 1) / K)
        M = sparse.vstack([sparse.diags(np.sqrt(wts)) @ A, lam * D, 10 * G]).tocsr()
        d = lsqr(M, np.r_[np.sqrt(wts) * y, np.zeros(K - 1), 0.0], atol=1e-10, btol=1e-10, iter_lim=2000)[0]
    return B @ d


ap = argparse.ArgumentParser()
ap.add_argument("--specimen", default="samples/cs20ng_grating_5um.png")
ap.add_argument("--shape", type=int, default=256)
ap.add_argument("--patterns", default="rosette,cycloid,spiral,square-spiral")
args = ap.parse_args()
spec = read_specimen(args.specimen)
print("| pattern | fraction | bp [dB] | drift removed, bp [dB] |\n|---|---|---|---|")
for p in args.patterns.split(","):
    for f in (0.1, 0.2):
        run = image_specimen(spec, p, f, "mpc", "bp", 1.0, 0, (args.shape, args.shape), equal_time_raster=False,
                             as_instrument=False)
        s, z = run.scan.samples, run.specimen_z_m
        h, r, c = s["height_m"], s["row"], s["col"]
        fixed = reconstruct(h - estimate_drift(h, r, c, s["t_s"]), r, c, z.shape, method="bp")
        print(f"| {p} | {f:g} | {run.report['reconstruction']['psnr_db']:.2f} | "
              f"{image_metrics(z, fixed)['psnr_db']:.2f} |", flush=True)
