"""Regression check of the TargetScan refactor: python research/adaptive18/ref_scan.py save (on the old code), then
python research/adaptive18/ref_scan.py (on the new) prints the arrays that differ (none)."""
import sys, numpy as np
from afmscan.plan.planner import plan_scan
from afmscan.sim.scan import simulate_scan, ScanTiming
from afmscan.control import design_controller
from afmscan.stage.npxy100a import npxy100a
from afmscan.stage.truth import truth_plant
from afmscan.sim.specimens import *
m = npxy100a(); ctrl = design_controller(m); tr = truth_plant(m)
rng = np.random.default_rng(1); z = rng.standard_normal((64, 64)) * 1e-9
out = {}
for pat in ['mupath', 'random']:
    plan = plan_scan((64, 64), 2e-6, pat, 0.05, 3, mupath_length_m=200e-9)
    r = simulate_scan(plan, z, ctrl, tr, ScanTiming(line_rate_Hz=4), seed=5)
    for k, v in r.samples.items(): out[f'{pat}_s_{k}'] = v
    for k, v in r.trajectory.items(): out[f'{pat}_t_{k}'] = v
    out[f'{pat}_times'] = np.array([r.times_s[k] for k in sorted(r.times_s)])
    out[f'{pat}_lost'] = r.lost_targets; out[f'{pat}_mt'] = r.move_times_s
    out[f'{pat}_stats'] = np.array([v for k, v in sorted(r.stats.items()) if isinstance(v, (int, float))])
if sys.argv[1] == 'save':
    np.savez('/tmp/ref18_scan.npz', **out)
else:
    ref = np.load('/tmp/ref18_scan.npz')
    bad = [k for k in out if not np.array_equal(ref[k], out[k])]
    print('mismatch', bad, 'of', len(out))
