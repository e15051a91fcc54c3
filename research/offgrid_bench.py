"""Off-grid samples from simulated scans: the bilinear forward operator against rounding.

For each specimen x pattern x fraction, one scan is simulated as ``afmscan image`` does it
(plan, closed-loop MPC stage on the truth plant, heights where the stage really is, recorded
at the *measured* positions, which are fractional). The same samples are then reconstructed
by every method twice: with the bilinear (off-grid) forward operator and with positions
rounded to the nearest pixel, and scored against the specimen (AFM convention,
:func:`afmscan.recon.image_metrics`). The table also answers issue 14's imaging target:
on these runs, how far ``auto`` is from the best fixed method.

Run: ``python research/offgrid_bench.py --specimen samples/cs20ng_grating_5um.png``
(``--help`` for the options).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from afmscan._shared.fileio import write_text
from afmscan.control import MPCConfig, design_controller
from afmscan.io.level import apply_levelling
from afmscan.io.read import read_specimen
from afmscan.plan.planner import plan_scan
from afmscan.recon.api import BASELINES, reconstruct
from afmscan.recon.metrics import image_metrics
from afmscan.sim.scan import ScanTiming, simulate_scan
from afmscan.stage.npxy100a import npxy100a
from afmscan.stage.truth import truth_plant

__all__ = ["simulate_samples", "compare_operators", "main", "FIXED_METHODS"]

#: Fixed methods compared with ``auto`` (the baselines use their own position handling).
FIXED_METHODS = ("tps", "wbp", "bp-tv", "tv", "bp", "bp-vtv")


def simulate_samples(specimen_path, pattern="mupath", fraction=0.1, seed=0, shape=None,
                     levelling="plane"):
    """Simulate one scan of a specimen; returns ``(z_levelled, samples dict)``."""
    spec = read_specimen(specimen_path)
    if shape is not None and tuple(shape) != spec.z_m.shape:
        spec = spec.resampled(shape)
    z = apply_levelling(np.asarray(spec.z_m, float), levelling)       # as afmscan image levels
    model = npxy100a()
    ctrl = design_controller(model, MPCConfig())
    plan = plan_scan(z.shape, (float(spec.x_size_m), float(spec.y_size_m)), pattern, fraction, seed)
    scan = simulate_scan(plan, z, ctrl, truth_plant(model), ScanTiming(), "mpc", seed)
    return z, scan.samples


def compare_operators(z, samples, methods=("auto",) + FIXED_METHODS + BASELINES):
    """Reconstruct the samples with each method, bilinear and rounded; PSNR/SSIM/time rows."""
    rows = []
    v, r, c = samples["height_m"], samples["row"], samples["col"]
    err = np.hypot(samples["row"] - samples["true_row"], samples["col"] - samples["true_col"])
    off = np.hypot(r - np.rint(r), c - np.rint(c))
    for m in methods:
        for op in (("bilinear", "nearest") if m not in BASELINES else ("own",)):
            kw = {} if op == "own" else {"operator": op}
            t0 = time.perf_counter()
            res = reconstruct(v, r, c, z.shape, method=m, return_info=True, **kw)
            dt = time.perf_counter() - t0
            met = image_metrics(z, res.image)
            rows.append({"method": m, "operator": op, "psnr_db": met["psnr_db"], "ssim": met["ssim"],
                         "rel_error": met["rel_error"], "time_s": dt,
                         "choice": res.method if m == "auto" else None,
                         "n_samples": int(len(v)), "offset_px_median": float(np.median(off)),
                         "sensor_error_px_rms": float(np.sqrt(np.mean(err ** 2)))})
    return rows


def main(argv=None):
    """Command line: simulate scans and print the operator comparison (and JSON with --json)."""
    p = argparse.ArgumentParser(prog="python research/offgrid_bench.py",
                                description=__doc__.splitlines()[0])
    p.add_argument("--specimen", action="append", required=True, help="height map file (repeat)")
    p.add_argument("--patterns", default="mupath,random")
    p.add_argument("--fractions", default="0.1,0.15")
    p.add_argument("--shape", default=None, help="ROWSxCOLS (default: the file's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--methods", default=None, help="comma-separated (default: auto, the fixed "
                                                   "methods and the baselines)")
    p.add_argument("--json", dest="json_out", default=None, help="write all rows to this file")
    a = p.parse_args(argv)
    shape = tuple(int(s) for s in a.shape.lower().split("x")) if a.shape else None
    methods = tuple(a.methods.split(",")) if a.methods else ("auto",) + FIXED_METHODS + BASELINES
    allrows = []
    for spec in a.specimen:
        for pat in a.patterns.split(","):
            for frac in (float(f) for f in a.fractions.split(",")):
                t0 = time.perf_counter()
                z, s = simulate_samples(spec, pat, frac, a.seed, shape)
                ts = time.perf_counter() - t0
                rows = compare_operators(z, s, methods)
                for r in rows:
                    r.update({"specimen": spec, "pattern": pat, "fraction": frac,
                              "shape": list(z.shape)})
                allrows += rows
                print(f"## {spec} {pat} {frac:g} {z.shape[0]}x{z.shape[1]}: {rows[0]['n_samples']} "
                      f"samples, median offset from pixel centre {rows[0]['offset_px_median']:.2f} px, "
                      f"sensor error {rows[0]['sensor_error_px_rms']:.2f} px rms (scan {ts:.0f} s)")
                print("| method | operator | PSNR (dB) | SSIM | time (s) | choice |")
                print("|---|---|---:|---:|---:|---|")
                for r in rows:
                    print(f"| {r['method']} | {r['operator']} | {r['psnr_db']:.2f} | {r['ssim']:.3f} | "
                          f"{r['time_s']:.2f} | {r['choice'] or ''} |")
                bil = {r["method"]: r for r in rows if r["operator"] in ("bilinear", "own")}
                fixed = [m for m in bil if m not in ("auto",)]
                if "auto" in bil and fixed:
                    best = max(fixed, key=lambda m: bil[m]["psnr_db"])
                    print(f"auto {bil['auto']['psnr_db']:.2f} dB vs best fixed {best} "
                          f"{bil[best]['psnr_db']:.2f} dB: {bil['auto']['psnr_db'] - bil[best]['psnr_db']:+.2f} dB")
                sys.stdout.flush()
    if a.json_out:
        write_text(a.json_out, json.dumps(allrows, indent=1), overwrite=True)
    return allrows


if __name__ == "__main__":      # pragma: no cover
    main()
