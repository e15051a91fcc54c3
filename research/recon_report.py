"""Markdown tables of issue 14 from a benchmark's results.json (per set, and ``auto`` per case).

Run: ``python research/recon_report.py RESULTS.json``.
"""
import json
import sys

import numpy as np

from afmscan.bench.recon_bench import paired_cases


def main(argv=None):
    """Print the summary per set and the per-case ``auto`` tables."""
    argv = sys.argv[1:] if argv is None else argv
    with open(argv[0]) as fh:
        res = json.load(fh)
    _print(res)


def _print(res):
    rows = res["rows"]
    methods = [m for m in res["config"]["methods"] if m != "biharmonic"]
    print("### Summary per set (every method against biharmonic on the same samples)\n")
    print("| set | method | cases | mean Δ PSNR (dB) | N1 cases passing | worst Δ PSNR | worst Δ SSIM | mean PSNR | mean SSIM | median time 512² (s) | median CPU 512² (s) | median time ratio 512² | median CPU ratio 512² |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for st in ("calibration", "reported"):
        for m in methods:
            pc = [p for p in paired_cases(rows, m) if p["set"] == st]
            if not pc: continue
            ok = [p for p in pc if p["d_psnr_db"] >= -0.1 and p["d_ssim"] >= -0.005]
            big = [p for p in pc if p["size"] == 512]
            print(f"| {st} | {m} | {len(pc)} | {np.mean([p['d_psnr_db'] for p in pc]):+.2f} | {len(ok)}/{len(pc)} | "
                  f"{min(p['d_psnr_db'] for p in pc):+.2f} | {min(p['d_ssim'] for p in pc):+.4f} | "
                  f"{np.mean([p['psnr_db'] for p in pc]):.2f} | {np.mean([p['ssim'] for p in pc]):.3f} | "
                  f"{np.median([p['time_s'] for p in big]):.3f} | {np.median([p['cpu_s'] for p in big]):.3f} | "
                  f"{np.median([p['time_ratio'] for p in big]):.3f} | {np.median([p['cpu_ratio'] for p in big]):.3f} |")
        pc = [p for p in paired_cases(rows, "auto") if p["set"] == st]
        b = [p for p in pc]
        print(f"| {st} | biharmonic | {len(b)} | 0 | | | | {np.mean([p['ref_psnr_db'] for p in b]):.2f} | {np.mean([p['ref_ssim'] for p in b]):.3f} | "
              f"{np.median([p['ref_time_s'] for p in b if p['size']==512]):.3f} | {np.median([p['cpu_s']/p['cpu_ratio'] for p in b if p['size']==512]):.3f} | 1 | 1 |")
    for st in ("calibration", "reported"):
        print(f"\n### `auto` per case, {st} set\n")
        print("| image | size | pattern | frac | biharmonic PSNR / SSIM | auto PSNR / SSIM | Δ PSNR | Δ SSIM | time (s) | × bih (wall) | CPU (s) | × bih (CPU) | choice | N1 |")
        print("|---|---:|---|---:|---|---|---:|---:|---:|---:|---:|---:|---|---|")
        byk = {(r["image"], r["size"], r["pattern"], round(r["fraction"], 6)): r for r in rows if r["method"] == "auto"}
        for p in sorted([p for p in paired_cases(rows, "auto") if p["set"] == st], key=lambda p: (p["image"], p["size"], p["pattern"], p["fraction"])):
            r = byk[(p["image"], p["size"], p["pattern"], round(p["fraction"], 6))]
            ch = r.get("choice") or ""
            cp = r.get("choice_params") or {}
            if ch in ("blend", "hybrid"):
                ch += f" {cp.get('alpha', cp.get('tau'))} ({cp.get('sparse')})"
            elif "smoothing" in cp: ch += " " + str(cp.get("energy", "")) + " s=" + format(cp["smoothing"], "g")
            elif cp.get("lam"): ch += f" λ={cp['lam']:.3g}"
            ok = "PASS" if p["d_psnr_db"] >= -0.1 and p["d_ssim"] >= -0.005 else "**MISS**"
            print(f"| {p['image']} | {p['size']}{'↑' if p['upsampled'] else ''} | {p['pattern']} | {p['fraction']:g} | {p['ref_psnr_db']:.2f} / {p['ref_ssim']:.3f} | "
                  f"{p['psnr_db']:.2f} / {p['ssim']:.3f} | {p['d_psnr_db']:+.2f} | {p['d_ssim']:+.4f} | {p['time_s']:.2f} | {p['time_ratio']:.3f} | {p['cpu_s']:.2f} | {p['cpu_ratio']:.3f} | {ch} | {ok} |")


if __name__ == "__main__":      # pragma: no cover
    main()
