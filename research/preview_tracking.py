"""Tracking error per continuous path: reference feed (none / preview / lead / preview+lead),
MPC vs saturated linear law, 1 and 10 Hz line rates, on the shipped CS-20NG grating (256 px).

    python research/preview_tracking.py [--rates 1,10] [--patterns spiral,...] [--fraction 0.1]

Prints one Markdown row per pattern and rate: RMS / max tracking error (nm, setpoint minus
measured position, 2-D) per feed and controller, and the true-position RMS.
"""
import argparse
import time

import numpy as np

from afmscan.control import MPCConfig, design_controller
from afmscan.io.read import read_specimen
from afmscan.plan.paths import CONTINUOUS_PATTERNS as PATH_PATTERNS
from afmscan.plan.planner import plan_pattern
from afmscan.sim.path_scan import simulate_path
from afmscan.sim.reference_feed import ReferenceFeed
from afmscan.sim.scan import ScanTiming
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant

FEEDS = {"none": ReferenceFeed(False, False), "preview": ReferenceFeed(True, False),
         "lead": ReferenceFeed(False, True), "preview+lead": ReferenceFeed(True, True)}

ap = argparse.ArgumentParser()
ap.add_argument("--rates", default="1,10")
ap.add_argument("--patterns", default=",".join(PATH_PATTERNS))
ap.add_argument("--fraction", type=float, default=0.1)
ap.add_argument("--controllers", default="mpc,linear")
ap.add_argument("--feeds", default=",".join(FEEDS))
ap.add_argument("--tuning", default="default")
a = ap.parse_args()

spec = read_specimen("samples/cs20ng_grating_5um_256.gwy")
z = spec.z_m - spec.z_m.mean()
size = (float(spec.x_size_m), float(spec.y_size_m))
model = npxy100a()
ctrl = design_controller(model, MPCConfig.named(a.tuning))
truth = truth_plant(model)
for name, f in FEEDS.items():
    print(f"feed {name}: {f.summary(ctrl)}")
feeds = a.feeds.split(",")
ctrls = a.controllers.split(",")
print("| pattern | rate | " + " | ".join(f"{f} {c}" for f in feeds for c in ctrls) + " |")
print("|---|---|" + "---|" * (len(feeds) * len(ctrls)))
t0 = time.time()
for rate in (float(r) for r in a.rates.split(",")):
    for p in a.patterns.split(","):
        speed = ScanTiming(line_rate_Hz=rate).scan_speed_m_per_s(size[0])
        plan = plan_pattern(z.shape, size, p, a.fraction, 0, Ts_s=model.Ts_s, speed_m_per_s=speed)
        cells = []
        for fn in feeds:
            for c in ctrls:
                res = simulate_path(plan, z, ctrl, truth, ScanTiming(line_rate_Hz=rate), c, 0, feed=FEEDS[fn],
                                    check_speed=False)
                st = res.stats
                cells.append(f"{st['tracking_error_rms_m'] * 1e9:.3g} / {st['tracking_error_max_m'] * 1e9:.3g}"
                             f" ({st['tracking_error_true_rms_m'] * 1e9:.3g})")
        print(f"| {p} | {rate:g} Hz | " + " | ".join(cells) + " |", flush=True)
print(f"wall {time.time() - t0:.0f} s")
