"""Issue 27 (stop 35), adaptive on noise-level maps: where does the adaptive plan lose to the fixed one?

    python research/adaptive35/noise_map_diag.py SIZE FRACTION MAP [RULE[:k=v...]] [--methods tps,biharmonic,gmrf,auto]

Runs the bench's fixed and adaptive cases (afmscan.bench.adaptive_bench.run_case, same seeds) on one
map, keeps the samples, and reconstructs both sample sets with several methods, so that the plan's
effect and auto's choice are seen apart. Also prints the mean height's score (a flat image), each
round's activity test, and auto's choice with its held-out scores.
"""
import sys

import numpy as np
from scipy import ndimage

from afmscan.bench import adaptive_bench as ab
from afmscan.bench.recon_bench import default_image_paths, discover_images, prepare_images
from afmscan.plan.adaptive import AdaptiveConfig
from afmscan.recon import auto as auto_mod
from afmscan.recon.auto import auto_reconstruct
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics

# methods: any of afmscan.recon's, and "auto-noguard": auto with SSIM_MARGIN["paths"] = None
args = [a for a in sys.argv[1:] if not a.startswith("--")]
opts = dict(a[2:].split("=", 1) for a in sys.argv[1:] if a.startswith("--"))
size, frac, name = int(args[0]), float(args[1]), args[2]
rule = args[3] if len(args) > 3 else "erd"
methods = opts.get("methods", "tps,biharmonic,gmrf,auto").split(",")
images, _ = prepare_images(discover_images(default_image_paths()), [size])
z = next(im["z"] for im in images if im["name"] == name)
stage = ab._Stage()
s = ab.case_seed(name, size, f"{frac:.6f}", 0)
name_, *kv = rule.split(":")
over = {k: (v if k in ("estimate_method", "slope_method") else v == "1" if k in ("activity_test", "pipelined")
            else float(v)) for k, v in (x.split("=") for x in kv)}
flat = np.full_like(z, z.mean())
print(f"{name} {size}² {frac:g}: height spread (std) {z.std() * 1e12:.1f} pm; mean height alone "
      f"{image_metrics(z, flat)['psnr_db']:.2f} dB")
cases = {"fixed": ab.run_case(z, 5e-6, "mupath", frac, s, stage, keep=True),
         rule: ab.run_case(z, 5e-6, "adaptive", frac, s, stage, AdaptiveConfig(rule=name_, **over), keep=True)}
for label, c in cases.items():
    smp = c["samples"]
    extra = f" tests {c.get('activity_tests', '')}" if "activity_tests" in c else ""
    print(f"{label}: bench {c['psnr_db']:.2f} dB {c['ssim']:.3f} time {c['time_s']:.2f} s{extra}")
    for m in methods:
        guard = auto_mod.SSIM_MARGIN["paths"]
        if m == "auto-noguard":               # auto without its held-out SSIM guard (a diagnosis only)
            auto_mod.SSIM_MARGIN["paths"] = None
        try:
            res = reconstruct(smp["height_m"], smp["row"], smp["col"], z.shape, method=m.split("-")[0] if m.startswith("auto") else m,
                              return_info=True)
        finally:
            auto_mod.SSIM_MARGIN["paths"] = guard
        q = image_metrics(z, res.image)
        ch = f" chose {res.method} {str(res.params)[:80]}" if m.startswith("auto") else ""
        print(f"   {m:10s} {q['psnr_db']:6.2f} dB {q['ssim']:.3f}{ch}", flush=True)
    mask = np.zeros(z.shape, bool)
    mask[smp["row"].astype(int), smp["col"].astype(int)] = True
    d = ndimage.distance_transform_edt(~mask)
    print(f"   distance to data: mean {d.mean():.2f} px, p90 {np.percentile(d, 90):.2f}, max {d.max():.1f}; "
          f"rows hit {mask.any(1).mean():.3f}")

if "candidates" in opts:
    # auto's candidate table on both sample sets: raw and corrected held-out RMS, evidence, held-out SSIM
    for label, c in cases.items():
        smp = c["samples"]
        res = auto_reconstruct(smp["height_m"], smp["row"], smp["col"], z.shape)
        print(f"{label}: auto chose {res.method}; holdout {res.holdout}")
        for cd in res.candidates:
            print(f"   {cd['name']:8s} {str(cd['params'])[:90]:90s} raw {cd['holdout_rms_m'] * 1e12:7.2f} pm "
                  f"corr {cd['corrected_rms_m'] * 1e12:7.2f} z {cd['evidence_z']} ssim {cd['holdout_ssim']} "
                  f"ev {cd['evidence']} {'*' if cd['chosen'] else ''}")
