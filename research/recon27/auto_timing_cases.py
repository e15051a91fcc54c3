"""Issue 27: `auto`'s process CPU time at 512² (target <= 1 s on one core) per benchmark case, with
the chosen candidate and the image's PSNR/SSIM, against a saved earlier run.

Each case is the bench's (``afmscan bench recon``: the same maps, masks and seeds); ``auto`` is
timed by ``time.process_time`` around :func:`afmscan.recon.auto.auto_reconstruct` alone, warm (a
first call per process is discarded), best of ``--repeats``. Run with one thread:

    OMP_NUM_THREADS=1 python research/recon27/auto_timing_cases.py --set reported \
        --out before.json
    OMP_NUM_THREADS=1 python research/recon27/auto_timing_cases.py --set reported \
        --before before.json --out after.json

``--set`` is ``reported`` (circles, squares_holes, PMN-PT, sapphire, may12_WORKS) or
``calibration`` (:data:`afmscan.bench.recon_images.CALIBRATION`), or ``--maps a,b``. With
``--before`` each row prints the earlier CPU s, choice and PSNR/SSIM next to the new ones.
"""
import argparse
import json
import time

import numpy as np

from afmscan.bench.recon_cases import case_mask, make_cases
from afmscan.bench.recon_images import CALIBRATION, default_image_paths, discover_images, prepare_images
from afmscan.recon.auto import auto_reconstruct
from afmscan.recon.metrics import image_metrics

REPORTED = ("circles", "squares_holes", "PMN-PT", "sapphire", "may12_WORKS")

ap = argparse.ArgumentParser()
ap.add_argument("--set", choices=("reported", "calibration"), default="reported")
ap.add_argument("--maps", default=None)
ap.add_argument("--size", type=int, default=512)
ap.add_argument("--fractions", default="0.1,0.15,0.2")
ap.add_argument("--patterns", default="mupath,random")
ap.add_argument("--repeats", type=int, default=3)
ap.add_argument("--before", default=None)
ap.add_argument("--out", default=None)
a = ap.parse_args()
maps = a.maps.split(",") if a.maps else (REPORTED if a.set == "reported" else CALIBRATION)
images, _ = prepare_images(discover_images(default_image_paths()), [a.size])
images = [im for im in images if im["name"] in maps]
cases = make_cases(images, [float(f) for f in a.fractions.split(",")], a.patterns.split(","), ["auto"])
before = {}
if a.before:
    before = {(r["image"], r["pattern"], r["fraction"]): r for r in json.load(open(a.before))}
zs = {im["name"]: im["z"] for im in images}
rows_out = []
warm = False
print(f"{'case':34s} {'cpu_s':>13s} {'choice':>22s} {'PSNR dB':>15s} {'SSIM':>15s}")
for case in cases:
    z = zs[case["image"]]
    mask = case_mask(z.shape, case)
    r, c = np.nonzero(mask)
    v = z[mask]
    if not warm:
        auto_reconstruct(v, r, c, z.shape)
        warm = True
    best = np.inf
    for _ in range(a.repeats):
        c0 = time.process_time()
        res = auto_reconstruct(v, r, c, z.shape)
        best = min(best, time.process_time() - c0)
    m = image_metrics(z, res.image)
    choice = res.method + (f" a={res.params['alpha']}" if res.method == "blend" else
                           f" t={res.params['tau']}" if res.method == "hybrid" else "")
    if res.method in ("blend", "hybrid"):
        choice += f" {res.params['sparse']}"
    row = {"image": case["image"], "pattern": case["pattern"], "fraction": case["fraction"],
           "cpu_s": best, "choice": choice, "psnr_db": m["psnr_db"], "ssim": m["ssim"]}
    rows_out.append(row)
    b = before.get((row["image"], row["pattern"], row["fraction"]))
    name = f"{row['image']} {row['pattern']} {row['fraction']:.2f}"
    if b:
        print(f"{name:34s} {b['cpu_s']:5.2f} -> {best:5.2f} {b['choice']:>15s} -> {choice:15s} "
              f"{b['psnr_db']:6.2f} -> {m['psnr_db']:6.2f} {b['ssim']:.4f} -> {m['ssim']:.4f}", flush=True)
    else:
        print(f"{name:34s} {best:5.2f} {choice:22s} {m['psnr_db']:6.2f} {m['ssim']:.4f}", flush=True)
if a.out:
    json.dump(rows_out, open(a.out, "w"), indent=1)
