"""Issue 27: auto's gain over biharmonic per set and pattern, and the cases below it (N1: -0.1 dB or
-0.005 SSIM), from `afmscan bench recon ... --methods biharmonic,auto` results.json files.

    python research/recon27/gain_by_pattern.py OUT/results.json [OUT2/results.json ...]
"""
import json
import sys

import numpy as np

for path in sys.argv[1:]:
    rows = {(r["image"], r["size"], r["pattern"], r["fraction"], r["method"]): r
            for r in json.load(open(path))["rows"]}
    print("==", path)
    for st in ("calibration", "reported"):
        for pat in ("mupath", "random"):
            gains, below = [], []
            for k, r in rows.items():
                if r["method"] != "auto" or r["set"] != st or r["pattern"] != pat:
                    continue
                b = rows[k[:4] + ("biharmonic",)]
                dp, ds = r["psnr_db"] - b["psnr_db"], r["ssim"] - b["ssim"]
                gains.append(dp)
                if dp < -0.1 or ds < -0.005:
                    below.append(f"{k[0]}@{k[1]} {k[3]}: {dp:+.2f}/{ds:+.3f}")
            print(f"  {st:11s} {pat:6s}: mean gain {np.mean(gains):+.2f} dB (n={len(gains)}), below {len(below)}: "
                  + "; ".join(below))
