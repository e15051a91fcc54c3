"""Issue 27, continuous paths on the drifting instrument: the library's drift estimate
(:func:`afmscan.recon.path_drift.estimate_trace_drift`) subtracted with no gate, against the raw
samples, both reconstructed by plain DCT (bp). It shows why the library gates the correction
(:func:`afmscan.recon.path_drift.correct_trace_drift`, applied by imaging.run to continuous paths):
it helps where the pitch is well below the features and can hurt where pairs across passes straddle
the grating's edges.

    python research/recon27/path_drift.py [--shape 256] [--patterns rosette,cycloid,spiral,square-spiral]
"""
import argparse

from afmscan.imaging.run import image_specimen
from afmscan.io import read_specimen
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics
from afmscan.recon.path_drift import estimate_trace_drift

ap = argparse.ArgumentParser()
ap.add_argument("--specimen", default="samples/cs20ng_grating_5um.png")
ap.add_argument("--shape", type=int, default=256)
ap.add_argument("--patterns", default="rosette,cycloid,spiral,square-spiral")
args = ap.parse_args()
spec = read_specimen(args.specimen)
print("| pattern | fraction | bp [dB] | drift removed (no gate), bp [dB] |\n|---|---|---|---|")
for p in args.patterns.split(","):
    for f in (0.1, 0.2):
        run = image_specimen(spec, pattern=p, fraction=f, controller="mpc", recon="bp", line_rate_Hz=1.0, seed=0,
                             shape=(args.shape, args.shape), equal_time_raster=False, as_instrument=False,
                             path_drift=False)
        s, z = run.scan.samples, run.specimen_z_m
        h, r, c, t = s["height_m"], s["row"], s["col"], s["t_s"]
        fixed = reconstruct(h - estimate_trace_drift(h, r, c, t).at(t), r, c, z.shape, method="bp")
        print(f"| {p} | {f:g} | {run.report['reconstruction']['psnr_db']:.2f} | "
              f"{image_metrics(z, fixed)['psnr_db']:.2f} |", flush=True)
