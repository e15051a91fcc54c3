"""Issue 27 (stop 35): how much of a trace's z-drift estimate error is a linear trend in time.

    python research/continuous35/drift_error_structure.py DUMP_DIR PATTERN FRACTION [--free-rate=0|1]

From a dump of research/continuous35/dump_runs.py: the error of ``estimate_trace_drift`` (the full
trace's fit, as ``correct_trace_drift`` makes it) against the true drift (re-drawn from the seed),
its linear-in-time part, a plane in space, and bp's PSNR before and after plane-levelling the image.
``--free-rate=0`` is the penalty of before stop 35 (raw first differences).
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
z = d["z"]
h, r, c, t = d["height_m"], d["row"], d["col"], d["t_s"]
inst = load_instrument("npxy100a-2019")
o = np.argsort(t, kind="stable")
td = np.empty_like(t)
td[o] = ZErrorStreams(inst.z, npxy100a().Ts_s, 0).drift(t[o])
td -= td.mean()
extra = {"free_rate": opts["free-rate"] == "1"} if "free-rate" in opts else {}
res = correct_trace_drift(h, r, c, t, z.shape, seed=0, **extra)
e = res.drift.at(t)
e = e - e.mean() - td
A = np.column_stack([np.ones_like(t), t - t.mean()])
lin = A @ np.linalg.lstsq(A, e, rcond=None)[0]
B = np.column_stack([np.ones_like(t), r, c])
pl = B @ np.linalg.lstsq(B, e, rcond=None)[0]
print(f"{args[1]} {args[2]}: error rms {e.std() * 1e9:.2f} nm; linear in time {lin.std() * 1e9:.2f} "
      f"({(lin.std() / e.std()) ** 2:.0%} of the variance), rest {(e - lin).std() * 1e9:.2f}; "
      f"plane in space {pl.std() * 1e9:.2f}, rest {(e - pl).std() * 1e9:.2f}")
img = reconstruct(res.heights_m, r, c, z.shape, method="bp")
yy, xx = np.mgrid[:z.shape[0], :z.shape[1]]
P = np.column_stack([np.ones(z.size), yy.ravel(), xx.ravel()])
lv = img - (P @ np.linalg.lstsq(P, img.ravel(), rcond=None)[0]).reshape(z.shape)
print(f"   bp {image_metrics(z, img)['psnr_db']:.2f} dB, plane-levelled {image_metrics(z, lv)['psnr_db']:.2f} dB")
