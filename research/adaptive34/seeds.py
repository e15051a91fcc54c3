"""Seed spread of fixed against adaptive (default rule) on one map at one fraction.

    python research/adaptive34/seeds.py MAP FRACTION SEEDS

SEEDS: comma-separated bench seeds (0 is the bench's); per seed the PSNR / SSIM of both plans,
auto's choice, and the PSNR of gmrf and wbp on the same samples.
"""
import sys

from afmscan.bench import adaptive_bench as ab
from afmscan.bench.recon_bench import default_image_paths, discover_images, prepare_images
from afmscan.plan.adaptive import AdaptiveConfig
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics

name, frac = sys.argv[1], float(sys.argv[2])
seeds = [int(s) for s in sys.argv[3].split(",")]
images, _ = prepare_images(discover_images(default_image_paths()), [512])
z = next(im["z"] for im in images if im["name"] == name)
stage = ab._Stage()
for seed in seeds:
    s = ab.case_seed(name, 512, f"{frac:.6f}", seed)
    line = f"{name} {frac:g} seed {seed}"
    for label, pattern, cfg in (("fixed", "mupath", None), ("adaptive", "adaptive", AdaptiveConfig())):
        r = ab.run_case(z, 5e-6, pattern, frac, s, stage, cfg, keep=True)
        S = r["samples"]
        res = reconstruct(S["height_m"], S["row"], S["col"], z.shape, method="auto", return_info=True)
        alt = {m: image_metrics(z, reconstruct(S["height_m"], S["row"], S["col"], z.shape, method=m))["psnr_db"]
               for m in ("gmrf", "wbp")}
        line += (f" | {label} auto {r['psnr_db']:.2f} / {r['ssim']:.3f} ({res.method}) gmrf {alt['gmrf']:.2f} "
                 f"wbp {alt['wbp']:.2f}" + (f" tests {r.get('activity_tests', '')}" if pattern == "adaptive" else ""))
    print(line, flush=True)
