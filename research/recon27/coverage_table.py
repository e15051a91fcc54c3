"""Issue 27: calibration of gmrf's σ on the benchmark's maps and on the hardware scan.

Per map x pattern x fraction (the recon bench's cases: 256², μ-paths of round(51 N / 512) px
or random pixels, the bench's seeds, no noise) gmrf reconstructs and its σ is scored against
the map over the unsampled pixels (:func:`afmscan.recon.uncertainty.truth_calibration`: mean
difference removed): the fractions within ±1σ and ±2σ, and mean σ / RMS error. Then the
hardware scan's held-out calibration (every 8th whole μ-path held out, gmrf refitted on the
rest: :func:`afmscan.recon.uncertainty.holdout_calibration`).

    python research/recon27/coverage_table.py [--set calibration|reported|all] [--size 256]
        [--fractions 0.1,0.15,0.2] [--patterns random,mupath] [--maps A,B] [--no-hardware]
        [--method gmrf] [--raw] [--json out.json]

``--raw``: gmrf's posterior std as it comes (``calibrate_sigma=False``), else the calibrated σ
(:mod:`afmscan.recon.sigma_calibration`). ``--method`` other than gmrf scores that method's borrowed σ (``reconstruct(..., uncertainty=True)``:
gmrf's shape, calibrated on the method's own held-out residuals).
"""
import argparse
import json
import sys
import time

import numpy as np

from afmscan.bench.holdout_bench import VOLTS_TO_M, default_scan_path
from afmscan.bench.recon_cases import case_mask, make_cases
from afmscan.bench.recon_images import default_image_paths, discover_images, prepare_images
from afmscan.io.samples import read_samples
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics
from afmscan.recon.uncertainty import TARGET_1SIGMA, TARGET_2SIGMA, holdout_calibration, truth_calibration


def _ok(c1, c2):
    return "ok" if (TARGET_1SIGMA[0] <= c1 <= TARGET_1SIGMA[1] and TARGET_2SIGMA[0] <= c2 <= TARGET_2SIGMA[1]) \
        else "MISS"


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--set", default="reported", choices=("calibration", "reported", "all"))
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--fractions", default="0.1,0.15,0.2")
    ap.add_argument("--patterns", default="mupath,random")
    ap.add_argument("--maps", default="")
    ap.add_argument("--method", default="gmrf")
    ap.add_argument("--no-hardware", action="store_true")
    ap.add_argument("--raw", action="store_true", help="gmrf's σ without its held-out calibration")
    ap.add_argument("--json", default="")
    a = ap.parse_args(argv)
    images, _ = prepare_images(discover_images(default_image_paths()), [a.size])
    want = set(a.maps.split(",")) if a.maps else None
    images = [im for im in images if (want is None or im["name"] in want)]
    fr = [float(f) for f in a.fractions.split(",")]
    cases = [c for c in make_cases(images, fr, a.patterns.split(","), [a.method])
             if a.set == "all" or c["set"] == a.set]
    by = {im["name"]: im for im in images}
    kw = {"calibrate_sigma": False} if a.raw else {}
    rows = []
    print(f"{'map':18s} {'set':11s} {'pattern':7s} {'frac':>5s} {'±1σ':>6s} {'±2σ':>6s} {'σ/RMS':>6s} "
          f"{'PSNR':>6s} {'time':>5s}", flush=True)
    for case in cases:
        z = by[case["image"]]["z"]
        mask = case_mask(z.shape, case)
        r, c = np.nonzero(mask)
        t0 = time.perf_counter()
        res = reconstruct(z[mask], r, c, z.shape, method=a.method, return_info=True,
                          uncertainty=a.method != "gmrf", **kw)
        dt = time.perf_counter() - t0
        if res.uncertainty_m is None:
            print(f"{case['image']}: {a.method} gives no σ", flush=True)
            continue
        cal = truth_calibration(z, res.image, res.uncertainty_m, r, c)
        m = image_metrics(z, res.image)
        row = {"map": case["image"], "set": case["set"], "pattern": case["pattern"], "fraction": case["fraction"],
               "within_1sigma": cal["within_1sigma"], "within_2sigma": cal["within_2sigma"],
               "sigma_over_rms": cal["mean_std_m"] / cal["rms_error_m"], "psnr_db": m["psnr_db"], "time_s": dt,
               "chose": res.method, "uncertainty": res.params.get("uncertainty_calibration")}
        rows.append(row)
        print(f"{row['map']:18s} {row['set']:11s} {row['pattern']:7s} {row['fraction']:5.2f} "
              f"{row['within_1sigma']:6.3f} {row['within_2sigma']:6.3f} {row['sigma_over_rms']:6.2f} "
              f"{row['psnr_db']:6.2f} {dt:5.2f} {_ok(row['within_1sigma'], row['within_2sigma'])}"
              + ("" if res.method == a.method else f" ({res.method})"), flush=True)
    if rows:
        c1 = np.array([q["within_1sigma"] for q in rows])
        c2 = np.array([q["within_2sigma"] for q in rows])
        n_ok = sum(_ok(x, y) == "ok" for x, y in zip(c1, c2))
        print(f"{len(rows)} cases: ±1σ {c1.min():.3f}-{c1.max():.3f} (median {np.median(c1):.3f}), "
              f"±2σ {c2.min():.3f}-{c2.max():.3f} (median {np.median(c2):.3f}); in both bands: {n_ok}/{len(rows)}",
              flush=True)
    hw = None
    path = default_scan_path()
    if not a.no_hardware and path is not None:
        vals, hr, hc, shape = read_samples(path, channel="values_V")
        hw = holdout_calibration(vals * VOLTS_TO_M, hr, hc, shape, method=a.method, **kw)
        print(f"hardware scan ({hw['over']}, {hw['n']} samples): ±1σ {hw['within_1sigma']:.3f} "
              f"±2σ {hw['within_2sigma']:.3f} σ/RMS {hw['mean_std_m'] / hw['rms_error_m']:.2f} "
              f"{_ok(hw['within_1sigma'], hw['within_2sigma'])}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"rows": rows, "hardware": hw}, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
