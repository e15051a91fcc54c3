"""Issue 27: is a loss of adaptive against fixed (or of one rule against another) the plan or the
final reconstruction's choice?

    python research/adaptive34/plan_or_recon.py FRACTION MAP RULES

RULES: comma-separated like compare_rules.py (``fixed`` for the fixed plan, ``spread`` for the
spread-out plan without adaptation, ``erd``, ``std_slope:slope_method=tps``, ...). Every plan is
scanned as in the bench; its samples are reconstructed by auto (its choice printed) and by fixed
methods, all scored against the map; the map's mean is the baseline that predicts nothing.
"""
import sys

import numpy as np

from afmscan.bench import adaptive_bench as ab
from afmscan.bench.recon_bench import default_image_paths, discover_images, prepare_images
from afmscan.plan.adaptive import AdaptiveConfig
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics

frac, name, rules = float(sys.argv[1]), sys.argv[2], sys.argv[3].split(",")
images, _ = prepare_images(discover_images(default_image_paths()), [512])
z = next(im["z"] for im in images if im["name"] == name)
stage = ab._Stage()
s = ab.case_seed(name, 512, f"{frac:.6f}", 0)
print(f"{name} {frac:g}: the mean alone {image_metrics(z, np.full(z.shape, z.mean()))['psnr_db']:.2f} dB")
for rule in rules:
    if rule == "fixed":
        pattern, cfg = "mupath", None
    elif rule == "spread":
        pattern, cfg = "adaptive", AdaptiveConfig(first_round=1.0)
    else:
        rname, *kv = rule.split(":")
        over = {k: (v if k in ("estimate_method", "slope_method") else v == "1" if k in ("activity_test", "pipelined")
                    else float(v)) for k, v in (x.split("=") for x in kv)}
        pattern, cfg = "adaptive", AdaptiveConfig(rule=rname, **over)
    r = ab.run_case(z, 5e-6, pattern, frac, s, stage, cfg, keep=True)
    S = r["samples"]
    res = reconstruct(S["height_m"], S["row"], S["col"], z.shape, method="auto", return_info=True)
    line = f"{rule:28s} auto {r['psnr_db']:.2f} / {r['ssim']:.3f} ({res.method})"
    for m in ("tps", "biharmonic", "gmrf", "wbp", "bp", "bp-tv"):
        q = image_metrics(z, reconstruct(S["height_m"], S["row"], S["col"], z.shape, method=m))
        line += f" | {m} {q['psnr_db']:.2f} / {q['ssim']:.3f}"
    print(line + (f" tests {r.get('activity_tests', '')}" if pattern == "adaptive" else ""), flush=True)
