"""Markdown table of an ``afmscan bench offsets --json`` result (issue 27, per-path offsets).

    python research/recon27/offsets_bench_table.py OUT.json

Per map: the means over the seeds of the clean, corrupted and corrected PSNR, the recovered share per seed
(– where less than 1 dB was lost), the weights chosen, the no-offset change (mean and worst) and the CPU
time of the estimate; then the median and mean recovered over the cases losing >= 1 dB.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def main(path):
    res = json.load(open(path))
    rows = res["rows"]
    names = list(dict.fromkeys(r["name"] for r in rows))
    print("| map | clean dB | with offsets dB | corrected dB | recovered (seeds) | weight chosen | no-offset change dB (worst) | CPU s per estimate |")
    print("|---|---|---|---|---|---|---|---|")
    for nm in names:
        rs = [r for r in rows if r["name"] == nm]
        rec = "/".join("–" if r["recovered"] is None else f"{100 * r['recovered']:.0f}" for r in rs)
        rec = rec + " %" if any(r["recovered"] is not None for r in rs) else "–"
        w = "/".join(f"{r['joint_smoothing']:g}" for r in rs)
        noc = [r["no_offset_change_db"] for r in rs]
        cpu = [r.get("cpu_s", float("nan")) for r in rs]
        print(f"| {nm} | {np.mean([r['psnr_clean_db'] for r in rs]):.2f} | {np.mean([r['psnr_corrupted_db'] for r in rs]):.2f} "
              f"| {np.mean([r['psnr_corrected_db'] for r in rs]):.2f} | {rec} | {w} | {np.mean(noc):+.2f} ({min(noc):+.2f}) "
              f"| {np.median(cpu):.1f} ({min(cpu):.1f}–{max(cpu):.1f}) |")
    s = res["summary"]
    rec = [r["recovered"] for r in rows if r["recovered"] is not None]
    print(f"\ncases losing >= 1 dB: {len(rec)}; recovered median {100 * np.median(rec):.0f} %, mean {100 * np.mean(rec):.0f} % "
          f"(min {100 * min(rec):.0f}, max {100 * max(rec):.0f}); no-offset change mean {s['no_offset_change_db_mean']:+.2f} dB, "
          f"worst {s['no_offset_change_db_min']:+.2f} dB; CPU per estimate median {s.get('cpu_s_median', float('nan')):.1f} s, "
          f"max {s.get('cpu_s_max', float('nan')):.1f} s")


if __name__ == "__main__":
    main(sys.argv[1])
