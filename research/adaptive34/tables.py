"""Markdown tables of compare_rules.py outputs (its last line, JSON), one row per map.

    python research/adaptive34/tables.py OUT_FILE...
    python research/adaptive34/tables.py --combined RULE,RULE OUT_FILE...   (one table, rows map x fraction)

Cells: PSNR / SSIM (gain over fixed in dB), time ratio, the activity tests of the rounds chosen
from data (P: predictive, f: fell back to the spread-out allocation).
"""
import json
import sys

if sys.argv[1] == "--combined":
    rules = sys.argv[2].split(",")
    print("| map | fraction | fixed PSNR / SSIM | " + " | ".join(f"`{r}` PSNR / SSIM (gain dB)" for r in rules)
          + " | time ratio | rounds: activity test |")
    print("|---|---:|---:|" + "---:|" * len(rules) + "---:|---|")
    rows = [(row, json.loads(open(p).read().strip().splitlines()[-1])[0]["fixed"]["fraction"])
            for p in sys.argv[3:] for row in json.loads(open(p).read().strip().splitlines()[-1])]
    for row, frac in sorted(rows, key=lambda x: (x[0]["map"], x[1])):
        f = row["fixed"]
        cells = [f"{row[r]['psnr_db']:.2f} / {row[r]['ssim']:.3f} ({row[r]['psnr_db'] - f['psnr_db']:+.2f})" for r in rules]
        ratios = [row[r]["time_s"] / f["time_s"] for r in rules]
        tests = " / ".join(row[r].get("activity_tests", "") for r in rules)
        print(f"| {row['map']} | {frac:.0%} | {f['psnr_db']:.2f} / {f['ssim']:.3f} | " + " | ".join(cells)
              + f" | {min(ratios):.3f}–{max(ratios):.3f} | {tests} |")
    sys.exit()

for path in sys.argv[1:]:
    rows = json.loads(open(path).read().strip().splitlines()[-1])
    rules = [k for k in rows[0] if k not in ("map", "set", "fixed")]
    frac = rows[0]["fixed"]["fraction"]
    print(f"\n{path}: {frac:.0%}\n")
    print("| map | set | fixed | " + " | ".join(f"`{r}`" for r in rules) + " |")
    print("|---|---|---:|" + "---:|" * len(rules))
    for row in rows:
        f = row["fixed"]
        cells = [f"{row[r]['psnr_db']:.2f} / {row[r]['ssim']:.3f} ({row[r]['psnr_db'] - f['psnr_db']:+.2f}), "
                 f"×{row[r]['time_s'] / f['time_s']:.3f}" + (f", {row[r]['activity_tests']}" if row[r].get('activity_tests') else "")
                 for r in rules]
        print(f"| {row['map']} | {row['set']} | {f['psnr_db']:.2f} / {f['ssim']:.3f} | " + " | ".join(cells) + " |")
