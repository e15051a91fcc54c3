"""Edge-aware (IRLS) image term of the joint offset estimate: recovered share against the thin-plate
weight and the Huber threshold, on the bench's cases (issue 27, per-path offsets).

    python research/recon27/offsets_edge.py --maps PTO,gold111_stm_Z --seeds 0 --smoothings 0.1,1,10 \
        --variants 0:0,2:1,2:3
A variant ``n:k`` is ``n`` IRLS iterations with the Huber threshold ``k`` robust sds of the curvatures.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from afmscan.bench.offsets_bench import case_samples
from afmscan.bench.recon_bench import case_seed, default_image_paths, discover_images, prepare_images
from afmscan.recon import path_offsets as po
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", default="PTO,gold111_stm_Z")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--fraction", type=float, default=0.1)
    ap.add_argument("--smoothings", default="0.1,1,10")
    ap.add_argument("--variants", default="0:0,2:3")
    ap.add_argument("--scale", default="mad")
    ap.add_argument("--floor", type=float, default=0.0)
    ap.add_argument("--mode", default="all")
    args = ap.parse_args()
    names = args.maps.split(",")
    paths = [p for p in discover_images(default_image_paths()) if any(p.stem.startswith(nm) for nm in names)]
    images, _ = prepare_images(paths, (args.size,))
    for im in images:
        if im["name"] not in names:
            continue
        z = im["z"]
        shape = z.shape
        for sd in [int(x) for x in args.seeds.split(",")]:
            seed = case_seed(im["name"], sd)
            rows, cols, v, g, s, a, b = case_samples(z, args.fraction, seed)
            rows, cols = rows.astype(float), cols.astype(float)
            vo = v + a[g] + b[g] * s
            ok = np.ones(a.size, bool)
            red = po._Reduced(vo, rows, cols, shape, g, ok, po.SMOOTHING, "bilinear")

            def psnr(vals):
                return image_metrics(z, reconstruct(vals, rows, cols, shape, method="tps"))["psnr_db"]

            clean, bad = psnr(v), psnr(vo)
            _, _, pinfo = po._pairwise(vo, rows, cols, g, s, ok, True, po.MAX_GAP_PX)
            row = {"name": im["name"], "seed": sd, "lost": clean - bad}
            for var in args.variants.split(","):
                n_irls, k = var.split(":")
                for sm in [float(x) for x in args.smoothings.split(",")]:
                    t0 = time.perf_counter()
                    ae, be, info = po._joint(vo, rows, cols, shape, g, s, ok, True, po.MAX_GAP_PX, smoothing=sm,
                                             priors=pinfo, n_irls=int(n_irls), edge_k=float(k),
                                             edge_scale=args.scale, edge_floor=args.floor, edge_mode=args.mode)
                    dt = time.perf_counter() - t0
                    th = red.gauge(np.concatenate([ae, be]))
                    rec = (psnr(vo - red.B(th)) - bad) / (clean - bad)
                    row[f"{var}@{sm:g}"] = round(100 * rec, 1)
                    row[f"t{var}@{sm:g}"] = round(dt, 1)
                    row[f"cg{var}@{sm:g}"] = info.get("n_cg_irls")
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
