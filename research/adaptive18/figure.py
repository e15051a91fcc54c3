"""The docs figure of the rounds (docs/figures/adaptive-rounds.png): the SBS-PMMA 10 % runs of
`afmscan bench adaptive` (same map preparation, stage and seed, so the same scans as its table),
drawn by afmscan.viz.adaptive_figure.plot_rounds as a palette PNG small enough for the repository.

Usage: python research/adaptive18/figure.py OUT.png [MAP] [DPI] [COLOURS]
"""
import sys

from afmscan.bench.adaptive_bench import _seed, _Stage, figure_from_result, run_case
from afmscan.bench.recon_bench import default_image_paths, discover_images, prepare_images

out = sys.argv[1]
name = sys.argv[2] if len(sys.argv) > 2 else "SBS-PMMA"
dpi = float(sys.argv[3]) if len(sys.argv) > 3 else 80
colours = int(sys.argv[4]) if len(sys.argv) > 4 else 48
ims, _ = prepare_images(discover_images(default_image_paths()), [512])
im = next(i for i in ims if i["name"] == name)
st, s = _Stage(), _seed(name, 512, f"{0.1:.6f}", 0)
f = run_case(im["z"], 5e-6, "mupath", 0.1, s, st, keep=True)
a = run_case(im["z"], 5e-6, "adaptive", 0.1, s, st, keep=True)
print(f"{name}: fixed {f['psnr_db']:.2f} dB / {f['ssim']:.3f}, adaptive {a['psnr_db']:.2f} dB / {a['ssim']:.3f}")
figure_from_result({"name": name, "z": im["z"], "fixed": f, "adaptive": a}, out, overwrite=True, dpi=dpi,
                   colours=colours)
