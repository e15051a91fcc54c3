"""Fixed μ-paths against the adaptive rules at one fraction, per map (issue 27: std x slope rule).

    python research/adaptive27/compare_rules.py SIZE FRACTION RULES MAPS...

RULES: comma-separated adaptive rules (``erd``: a d^alpha; ``std_slope``: posterior std x slope),
each optionally with ``:key=value`` AdaptiveConfig overrides (e.g. ``std_slope:std_power=2``).
Same cases as ``afmscan bench adaptive`` (its run_case, seeds and map preparation). Prints one line
per map, then every case's figures as one JSON line.
"""
import json
import sys
import time

from afmscan.bench import adaptive_bench as ab
from afmscan.bench.recon_bench import default_image_paths, discover_images, image_set, prepare_images
from afmscan.plan.adaptive import AdaptiveConfig

size, frac = int(sys.argv[1]), float(sys.argv[2])
rules = sys.argv[3].split(",")
maps = sys.argv[4:]
images, _ = prepare_images(discover_images(default_image_paths()), [size])
images = [im for im in images if not maps or im["name"] in maps]
stage = ab._Stage()
rows = []
for im in images:
    name, z = im["name"], im["z"]
    s = ab.case_seed(name, size, f"{frac:.6f}", 0)
    t0 = time.perf_counter()
    row = {"map": name, "set": image_set(name), "fixed": ab._strip(ab.run_case(z, 5e-6, "mupath", frac, s, stage))}
    for rule in rules:
        name_, *kv = rule.split(":")
        over = {k: (v if k in ("estimate_method", "slope_method") else v == "1" if k in ("activity_test", "pipelined") else float(v))
                for k, v in (x.split("=") for x in kv)}
        row[rule] = ab._strip(ab.run_case(z, 5e-6, "adaptive", frac, s, stage, AdaptiveConfig(rule=name_, **over)))
    f = row["fixed"]
    print(f"{name:14s} {row['set']:11s} fixed {f['psnr_db']:6.2f} dB {f['ssim']:.3f} {f['time_s']:6.2f} s "
          f"[{f.get('recon_method', '')}] | "
          + " | ".join(f"{r} {row[r]['psnr_db']:6.2f} dB ({row[r]['psnr_db'] - f['psnr_db']:+.2f}) {row[r]['ssim']:.3f} "
                       f"x{row[r]['time_s'] / f['time_s']:.3f} cpu {row[r]['compute_cpu_s']:.2f} wait {row[r]['wait_s']:.2f}"
                       f" tests {row[r].get('activity_tests', '')} [{row[r].get('recon_method', '')}]"
                       for r in rules) + f"  [{time.perf_counter() - t0:.0f} s]", flush=True)
    rows.append(row)
print(json.dumps(rows, default=str))
