"""Issue 27: auto's gain over biharmonic per set and pattern, and the cases below it (N1: -0.1 dB or
-0.005 SSIM), from `afmscan bench recon ... --methods biharmonic,auto` results.json files. Several
files are read as one run (e.g. 256² and 512² run apart); a case in two files counts once (the last).

    python research/recon27/gain_by_pattern.py OUT/results.json [OUT2/results.json ...]
"""
import json
import sys

import numpy as np

rows = {}
for path in sys.argv[1:]:
    rows.update({(r["image"], r["size"], r["pattern"], r["fraction"], r["method"]): r
                 for r in json.load(open(path))["rows"]})
print("==", ", ".join(sys.argv[1:]))
print("| set | pattern | cases | mean gain PSNR | mean gain SSIM | below biharmonic |\n|---|---|---|---|---|---|")
for st in ("calibration", "reported"):
    for pat in ("mupath", "random", "both"):
        gains, sg, below = [], [], []
        for k, r in sorted(rows.items()):
            if r["method"] != "auto" or r["set"] != st or (pat != "both" and r["pattern"] != pat):
                continue
            b = rows.get(k[:4] + ("biharmonic",))
            if b is None:
                continue
            dp, ds = r["psnr_db"] - b["psnr_db"], r["ssim"] - b["ssim"]
            gains.append(dp)
            sg.append(ds)
            if dp < -0.1 or ds < -0.005:
                below.append(f"{k[0]}@{k[1]} {k[2] if pat == 'both' else ''}{k[3]}: {dp:+.2f}/{ds:+.3f}")
        if gains:
            print(f"| {st} | {pat} | {len(gains)} | {np.mean(gains):+.2f} dB | {np.mean(sg):+.4f} | "
                  f"{len(below)}{': ' + '; '.join(below) if below else ''} |")
