"""Issue 27 (stop 35): keep the samples of continuous-path runs at 512² for offline study.

    python research/continuous35/dump_runs.py OUT_DIR PATTERN,... FRACTION,... [--z-off a,b] [--seed 0]

One ``image_specimen`` run per case, as ``afmscan compare`` makes it (shipped grating, mpc, 1 Hz,
npxy100a-2019): writes ``OUT_DIR/PATTERN_FRACTION.npz`` with the samples (measured and true
positions, heights before and after the drift correction, times), the levelled specimen, the
specimen as the tip sees it and auto's image.
"""
import os
import sys
from dataclasses import replace

import numpy as np

from afmscan.imaging.run import LEVELLING, image_specimen
from afmscan.io import read_specimen
from afmscan.sim.instrument import load_instrument
from afmscan.sim.specimens import tip_dilate

args = [a for a in sys.argv[1:] if not a.startswith("--")]
opts = dict(a[2:].split("=", 1) for a in sys.argv[1:] if a.startswith("--"))
out, patterns, fractions = args[0], args[1].split(","), [float(f) for f in args[2].split(",")]
seed = int(opts.get("seed", 0))
inst = load_instrument("npxy100a-2019")
z_off = [k for k in opts.get("z-off", "").split(",") if k]
if z_off:
    inst = replace(inst, z=replace(inst.z, **{k: 0.0 for k in z_off}))
spec = read_specimen("samples/cs20ng_grating_5um.png")
shape = (512, 512)
spec = spec.resampled(shape) if spec.shape != shape else spec
z = LEVELLING["plane"](np.asarray(spec.z_m, float))
size = (spec.x_size_m, spec.y_size_m)
zd = tip_dilate(z, (size[1] / shape[0], size[0] / shape[1]), inst.z.tip_radius_m) if inst.z.tip_radius_m else z
os.makedirs(out, exist_ok=True)
for p in patterns:
    for f in fractions:
        run = image_specimen(spec, pattern=p, fraction=f, controller="mpc", recon="auto", line_rate_Hz=1.0, seed=seed,
                             shape=None, equal_time_raster=False, as_instrument=False, instrument=inst)
        s = run.scan.samples
        rep = run.report["reconstruction"]
        np.savez_compressed(os.path.join(out, f"{p}_{f:g}.npz"), z=z, zd=zd, recon=run.reconstruction_m,
                            **{k: np.asarray(s[k]) for k in ("row", "col", "true_row", "true_col", "height_m", "t_s")})
        print(p, f, rep["psnr_db"], rep.get("choice", {}).get("method"), rep.get("path_drift"), flush=True)
