"""Issue 27: for the cases of an ``auto_timing_ab.py`` output whose image changed, both trees' PSNR / SSIM
minus biharmonic's (the same bench case).

    python research/recon27/auto_timing_vs_biharmonic.py ab.json 512
"""
import json, sys, numpy as np
from afmscan.bench.recon_cases import case_mask, make_cases
from afmscan.bench.recon_images import default_image_paths, discover_images, prepare_images
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics
f, size = sys.argv[1], int(sys.argv[2])
rows = [x for x in json.load(open(f)) if x["image_diff_rel"] > 0]
want = {(x["image"], x["pattern"], x["fraction"]): x for x in rows}
images, _ = prepare_images(discover_images(default_image_paths()), [size])
images = [im for im in images if im["name"] in {k[0] for k in want}]
zs = {im["name"]: im["z"] for im in images}
for case in make_cases(images, [0.1, 0.15, 0.2], ["mupath", "random"], ["auto"]):
    k = (case["image"], case["pattern"], case["fraction"])
    if k not in want: continue
    z = zs[k[0]]; m = case_mask(z.shape, case); r, c = np.nonzero(m)
    mb = image_metrics(z, reconstruct(z[m], r, c, z.shape, method="biharmonic"))
    a, b = want[k]["a"], want[k]["b"]
    print(f"{k[0]} {k[1]} {k[2]:.2f}: vs biharmonic PSNR {a['psnr_db']-mb['psnr_db']:+.2f} -> {b['psnr_db']-mb['psnr_db']:+.2f} dB, SSIM {a['ssim']-mb['ssim']:+.4f} -> {b['ssim']-mb['ssim']:+.4f}", flush=True)
