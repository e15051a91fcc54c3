"""Issue 26: the calibration rows under variants of the npxy100a-2019 profile (research, not the product).

    python research/instrument26/variants.py SEEDS KIND VARIANT...

KIND: cs or raster (which rows); VARIANT: name=key:value,key:value on the profile's z or timing
(e.g. tilt0=z.path_slope_mean:0,z.path_slope_sd:0; "base" for the profile as shipped).
Prints per variant the mean error (simulated - published) of PSNR and SSIM over the rows and seeds.
"""
import sys

import numpy as np

from afmscan.imaging import image_specimen
from afmscan.imaging.twin_bench import _load, default_data_path
from afmscan.sim.instrument import load_instrument
from afmscan.sim.specimens import cs20ng_specimen

from overrides import apply_overrides  # this folder's helper (run as python research/instrument26/...)

seeds = [int(s) for s in sys.argv[1].split(",")]
kind_want = sys.argv[2]
base = load_instrument("npxy100a-2019")
rows, _ = _load(default_data_path())
spec = cs20ng_specimen((512, 512))
for arg in sys.argv[3:]:
    name, _, spec_s = arg.partition("=")
    inst = apply_overrides(base, spec_s)
    errs = []
    for kind, frac, rate, psnr, ssim, _t in rows:
        if kind != kind_want or psnr is None:
            continue
        for s in seeds:
            if kind == "cs":
                run = image_specimen(spec, pattern="mupath", fraction=frac, recon="bp", line_rate_Hz=rate, seed=s, instrument=inst,
                                     equal_time_raster=False)
                r = run.report["as_instrument"]["reconstruction"]
            else:
                run = image_specimen(spec, pattern="raster", fraction=1.0, line_rate_Hz=rate, seed=s, instrument=inst,
                                     equal_time_raster=False)
                r = run.report["as_instrument"]["equal_time_raster"]
            errs.append((frac, rate, s, r["psnr_db"] - psnr, r["ssim"] - ssim))
    e = np.array(errs)
    by = {}
    for f, rt, s, dp, ds in errs:
        by.setdefault((f, rt), []).append((dp, ds))
    rows_s = "; ".join(f"{f:.2f}@{rt:g}: {np.mean([a for a, _ in v]):+.2f}/{np.mean([b for _, b in v]):+.3f}"
                       for (f, rt), v in by.items())
    print(f"{name}: dPSNR {e[:, 3].mean():+.2f} (max|.| {abs(e[:, 3]).max():.2f}) dSSIM {e[:, 4].mean():+.3f} "
          f"(max|.| {abs(e[:, 4]).max():.3f}) | {rows_s}", flush=True)
