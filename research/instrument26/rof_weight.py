"""Issue 26: the ROF weight of the scoring protocol (unpublished by the authors), fitted on the calibration rows.

Runs the CS rows of the 2019-04-26 calibration set once per seed and re-scores each reconstruction
against its own reference raster for a grid of ROF weights. Prints, per weight, the mean PSNR/SSIM
error against the published rows.

    python research/instrument26/rof_weight.py SEEDS [RATES] [part.key:value,...]

The optional third argument overrides profile values (as variants.py: e.g. z.path_slope_mean:0).
"""
import json
import sys

import numpy as np

from afmscan.imaging import image_specimen
from afmscan.imaging.as_instrument import InstrumentScoring, score_as_instrument_run
from afmscan.imaging.twin_bench import _load, default_data_path
from afmscan.sim.instrument import load_instrument
from afmscan.sim.specimens import cs20ng_specimen

from overrides import apply_overrides  # this folder's helper (run as python research/instrument26/...)

seeds = [int(s) for s in sys.argv[1].split(",")]
rates = [float(r) for r in sys.argv[2].split(",")] if len(sys.argv) > 2 and sys.argv[2] else [1.0, 2.0, 4.0, 5.0, 8.0]
weights = [None, 1e-9, 2e-9, 3e-9, 4e-9, 5e-9, 6e-9]
rows, _ = _load(default_data_path())
inst = apply_overrides(load_instrument("npxy100a-2019"), sys.argv[3] if len(sys.argv) > 3 else "")
spec = cs20ng_specimen((512, 512))
res = {}
for kind, frac, rate, psnr, ssim, _t in rows:
    if kind != "cs" or rate not in rates:
        continue
    for s in seeds:
        run = image_specimen(spec, pattern="mupath", fraction=frac, recon="bp", line_rate_Hz=rate, seed=s, instrument=inst,
                             equal_time_raster=False)
        for w in weights:
            r = score_as_instrument_run(run.reference_m, run.reconstruction_m,
                                        None, InstrumentScoring(rof_weight_m=w))["reconstruction"]
            res.setdefault(str(w), []).append((frac, rate, s, r["psnr_db"] - psnr, r["ssim"] - ssim))
        print(kind, frac, rate, s, flush=True)
for w, v in res.items():
    v = np.array(v)
    print(f"w={w}: dPSNR {v[:, 3].mean():+.2f} (max |.| {abs(v[:, 3]).max():.2f}), "
          f"dSSIM {v[:, 4].mean():+.3f} (max |.| {abs(v[:, 4]).max():.3f})")
json.dump(res, open(f"/tmp/rof_weight{len(sys.argv) > 3 and '-' + sys.argv[3] or ''}.json", "w"))
