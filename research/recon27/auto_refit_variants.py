"""Issue 27: paired quality/time of `auto` under variants of its module constants (the refit
studies behind DCT_REFIT_WARM). Each case runs every variant in turn (same process, same samples);
prints per variant CPU s (best of REPS) and the PSNR/SSIM change against the first variant.
A variant sets every constant it names; name the same constants in every variant.

    OMP_NUM_THREADS=1 [SIZE=256] [REPS=1] [ONLY=grid:mupath:0.10,...] \
        python research/recon27/auto_refit_variants.py \
        '[{"DCT_REFIT_WARM": {"points": null, "paths": null, "trace": null}},
          {"DCT_REFIT_WARM": {"points": [45, 3, 1.0], "paths": null, "trace": null}}]' [maps]
"""
import importlib
import json
import os
import sys
import time

import numpy as np
from afmscan.bench.recon_cases import case_mask, make_cases
from afmscan.bench.recon_images import CALIBRATION, default_image_paths, discover_images, prepare_images
from afmscan.recon.metrics import image_metrics
auto = importlib.import_module("afmscan.recon.auto")
variants = json.loads(sys.argv[1])   # list of dicts of module constants
maps = sys.argv[2].split(",") if len(sys.argv) > 2 else CALIBRATION
images, _ = prepare_images(discover_images(default_image_paths()), [int(os.environ.get('SIZE', '512'))])
images = [im for im in images if im["name"] in maps]
cases = make_cases(images, [0.1, 0.15, 0.2], ["mupath", "random"], ["auto"])
REPS = int(os.environ.get("REPS", "1"))
only = os.environ.get("ONLY")
if only:
    keep = {tuple(x.split(":")) for x in only.split(",")}
    cases = [c for c in cases if (c["image"], c["pattern"], f"{c['fraction']:.2f}") in keep]
z0 = images[0]["z"]; m0 = case_mask(z0.shape, cases[0]); r0, c0_ = np.nonzero(m0); auto.auto_reconstruct(z0[m0], r0, c0_, z0.shape)
zs = {im["name"]: im["z"] for im in images}
worst = [0.0] * len(variants); worst_s = [0.0] * len(variants)
for case in cases:
    z = zs[case["image"]]; mask = case_mask(z.shape, case); r, c = np.nonzero(mask)
    out = []
    for v in variants:
        for k, val in v.items(): setattr(auto, k, val)
        dt = np.inf
        for _ in range(REPS):
            c0 = time.process_time(); res = auto.auto_reconstruct(z[mask], r, c, z.shape); dt = min(dt, time.process_time() - c0)
        m = image_metrics(z, res.image); out.append((dt, m["psnr_db"], m["ssim"]))
    b = out[0]
    line = f"{case['image']:14s} {case['pattern']:6s} {case['fraction']:.2f} {res.method:6s} {res.params.get('alpha', res.params.get('tau', ''))!s:5s}"
    for i, o in enumerate(out):
        line += f" | {o[0]:.2f} {o[1]-b[1]:+.3f} {o[2]-b[2]:+.4f}"
        worst[i] = min(worst[i], o[1]-b[1]); worst_s[i] = min(worst_s[i], o[2]-b[2])
    print(line, f"  base {b[1]:.2f} {b[2]:.4f}", flush=True)
print("worst dPSNR", [round(w, 3) for w in worst], "worst dSSIM", [round(w, 4) for w in worst_s])
