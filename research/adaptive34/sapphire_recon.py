"""Issue 27, adaptive at 5 % on sapphire: is the loss the plan or the final reconstruction?

    python research/adaptive34/sapphire_recon.py [FRACTION] [MAP]

The fixed plan, the adaptive plan (default rule, with the activity test) and the spread-out plan
(first_round=1) are scanned as in the bench; each one's samples are reconstructed by auto (its
choice printed) and by fixed methods, and scored against the map; the map's mean is the baseline
that predicts nothing.
"""
import sys

import numpy as np

from afmscan.bench import adaptive_bench as ab
from afmscan.bench.recon_bench import default_image_paths, discover_images, prepare_images
from afmscan.plan.adaptive import AdaptiveConfig
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics

frac = float(sys.argv[1]) if len(sys.argv) > 1 else 0.05
name = sys.argv[2] if len(sys.argv) > 2 else "sapphire"
images, _ = prepare_images(discover_images(default_image_paths()), [512])
z = next(im["z"] for im in images if im["name"] == name)
stage = ab._Stage()
s = ab.case_seed(name, 512, f"{frac:.6f}", 0)
print(f"{name} {frac:g}: the mean alone {image_metrics(z, np.full(z.shape, z.mean()))['psnr_db']:.2f} dB")
for label, pattern, cfg in (("fixed", "mupath", None), ("adaptive", "adaptive", AdaptiveConfig()),
                            ("spread", "adaptive", AdaptiveConfig(first_round=1.0))):
    r = ab.run_case(z, 5e-6, pattern, frac, s, stage, cfg, keep=True)
    S = r["samples"]
    res = reconstruct(S["height_m"], S["row"], S["col"], z.shape, method="auto", return_info=True)
    ch = f"{res.method} {res.params}"
    line = f"{label:9s} auto {r['psnr_db']:.2f} dB ({r['ssim']:.3f}) choice {str(ch)[:120]}"
    for m in ("tps", "biharmonic", "gmrf", "wbp"):
        q = image_metrics(z, reconstruct(S["height_m"], S["row"], S["col"], z.shape, method=m))
        line += f" | {m} {q['psnr_db']:.2f}"
    print(line, flush=True)
