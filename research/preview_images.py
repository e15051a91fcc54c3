"""Image quality with and without the reference feed (preview + lead), per pattern and line rate,
on the shipped CS-20NG grating (256 px), MPC and saturated linear law; no equal-time raster.

    python research/preview_images.py [--rates 1,10] [--patterns ...] [--controllers mpc,linear]

Prints: pattern, rate, controller, then per feed PSNR (dB) / SSIM / tracking RMS / max (nm).
"""
import argparse
import time

from afmscan.control import MPCConfig, design_controller
from afmscan.imaging.run import image_specimen
from afmscan.io.read import read_specimen
from afmscan.plan.planner import PATTERNS
from afmscan.sim.reference_feed import ReferenceFeed
from afmscan.stage import npxy100a

FEEDS = {"none": ReferenceFeed(False, False), "preview": ReferenceFeed(True, False),
         "lead": ReferenceFeed(False, True), "preview+lead": ReferenceFeed(True, True)}
ap = argparse.ArgumentParser()
ap.add_argument("--rates", default="1,10")
ap.add_argument("--patterns", default=",".join(p for p in PATTERNS if p != "random"))
ap.add_argument("--controllers", default="mpc")
ap.add_argument("--feeds", default="none,preview+lead")
ap.add_argument("--fraction", type=float, default=0.1)
ap.add_argument("--specimen", default="samples/cs20ng_grating_5um_256.gwy")
ap.add_argument("--size", type=float, default=None)
ap.add_argument("--recon", default=None)
a = ap.parse_args()
spec = read_specimen(a.specimen, size_m=a.size)
print(f"specimen {a.specimen}, fraction {a.fraction}, recon {a.recon or 'auto (the default)'}")
model = npxy100a()
ctrl = design_controller(model, MPCConfig())
feeds = a.feeds.split(",")
print("| pattern | rate | controller | " + " | ".join(f"{f}: PSNR / SSIM / track RMS / max" for f in feeds) + " |")
print("|---|---|---|" + "---|" * len(feeds))
t0 = time.time()
for rate in (float(r) for r in a.rates.split(",")):
    for p in a.patterns.split(","):
        for c in a.controllers.split(","):
            cells = []
            for f in feeds:
                try:
                    run = image_specimen(spec, pattern=p, fraction=a.fraction, controller=c, recon=a.recon or "auto", line_rate_Hz=rate, model=model, stage_controller=ctrl,
                                         equal_time_raster=False, feed=FEEDS[f])
                except Exception as exc:   # a speed the pipeline refuses
                    cells.append(f"refused: {str(exc)[:60]}")
                    continue
                r = run.report
                tr = r["tracking"]
                mx = "-" if tr["max_m"] is None else f"{tr['max_m'] * 1e9:.3g}"
                cells.append(f"{r['reconstruction']['psnr_db']:.2f} / {r['reconstruction']['ssim']:.3f} / "
                             f"{tr['rms_m'] * 1e9:.3g} / {mx}")
            print(f"| {p} | {rate:g} Hz | {c} | " + " | ".join(cells) + " |", flush=True)
print(f"wall {time.time() - t0:.0f} s")
