"""Issue 27 (stop 35): what limits a continuous trace at 512², from the samples dump_runs.py kept.

    python research/continuous35/decompose.py DUMP_DIR PATTERN FRACTION [--method bp]

Each line reconstructs the same samples (``--method``, default bp: auto's choice on these traces)
with one error taken away, scored against the specimen and against the specimen as the tip sees it:
    measured      the samples as scanned, the drift correction as the run applied it
    raw           no z drift correction
    true z drift  the true z drift (the instrument's stream, re-drawn from the seed) subtracted
    true xy       the heights at the true tip positions (the lateral drift undone), drift corrected
    both          true positions and true z drift
and the drift estimate's error against the true drift.
"""
import os
import sys

import numpy as np

from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics
from afmscan.recon.path_drift import correct_trace_drift
from afmscan.sim.instrument import load_instrument
from afmscan.sim.z_errors import ZErrorStreams
from afmscan.stage.npxy100a import npxy100a

args = [a for a in sys.argv[1:] if not a.startswith("--")]
opts = dict(a[2:].split("=", 1) for a in sys.argv[1:] if a.startswith("--"))
d = np.load(os.path.join(args[0], f"{args[1]}_{float(args[2]):g}.npz"))
method = opts.get("method", "bp")
z, zd = d["z"], d["zd"]
h, r, c, t = d["height_m"], d["row"], d["col"], d["t_s"]
inst = load_instrument("npxy100a-2019")
order = np.argsort(t, kind="stable")
true_drift = np.empty_like(t)
true_drift[order] = ZErrorStreams(inst.z, npxy100a().Ts_s, int(opts.get("seed", 0))).drift(t[order])
true_drift -= true_drift.mean()
res = correct_trace_drift(h, r, c, t, z.shape, seed=int(opts.get("seed", 0)),
                          **({"free_rate": opts["free-rate"] == "1"} if "free-rate" in opts else {}))
est = h - res.heights_m
if not res.applied:
    est = res.drift.at(t) if res.drift is not None else 0 * t
est = est - np.mean(est)
print(f"{args[1]} {args[2]}: {len(h)} samples over {np.ptp(t):.1f} s; true drift rms {true_drift.std() * 1e9:.2f} nm, "
      f"ptp {np.ptp(true_drift) * 1e9:.2f}; estimate applied {res.applied}, error rms "
      f"{np.std(est - true_drift) * 1e9:.2f} nm (the full fit's error {np.std(res.drift.at(t) - np.mean(res.drift.at(t)) - true_drift) * 1e9:.2f}); "
      f"radius {res.drift.radius_px:.1f} px, {res.drift.n_pairs} pairs")


def score(label, heights, rows, cols):
    img = reconstruct(heights, rows, cols, z.shape, method=method)
    a, b = image_metrics(z, img), image_metrics(zd, img)
    print(f"   {label:14s} vs specimen {a['psnr_db']:6.2f} dB {a['ssim']:.3f} | vs tip's view {b['psnr_db']:6.2f} dB", flush=True)


score("measured", res.heights_m, r, c)
score("raw", h, r, c)
score("true z drift", h - true_drift, r, c)
tr = np.clip(d["true_row"], -0.5, z.shape[0] - 0.5)
tc = np.clip(d["true_col"], -0.5, z.shape[1] - 0.5)          # a drifted tip may sit just outside the field
score("true xy", res.heights_m, tr, tc)
score("both", h - true_drift, tr, tc)
