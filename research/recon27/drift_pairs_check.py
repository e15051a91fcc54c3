"""Why the drift correction finds no pairs on the square spiral at 512², 20 % (issue 27 re-check).

    python research/recon27/drift_pairs_check.py

Scans the shipped grating at 512² with the square spiral at 20 % (npxy100a-2019, seed 0, no drift
correction) and prints the trace-chunk length L (the pair radius of recon.path_drift), the path's
speed, the pairs within L and those far apart in time (> 4 L / speed): the ones the drift fit uses.
"""
import numpy as np
from scipy.spatial import cKDTree
from afmscan.imaging.run import image_specimen
from afmscan.io import read_specimen
from afmscan.recon.auto import trace_chunks
spec = read_specimen("samples/cs20ng_grating_5um.png").resampled((512, 512))
run = image_specimen(spec, pattern="square-spiral", fraction=0.2, controller="mpc", recon="tps", line_rate_Hz=1.0, seed=0,
                     shape=None, equal_time_raster=False, as_instrument=False, instrument="npxy100a-2019", path_drift=False)
s = run.scan.samples
r, c, t = (np.asarray(s[k], float) for k in ("row", "col", "t_s"))
lab, L = trace_chunks(r, c)
dt = np.abs(np.diff(t)); step = np.hypot(np.diff(r), np.diff(c))
speed = float(np.median(step[dt > 0] / dt[dt > 0]))
pairs = cKDTree(np.column_stack([r, c])).query_pairs(max(1.5, L), output_type="ndarray")
far = np.abs(t[pairs[:, 0]] - t[pairs[:, 1]]) > 4 * max(1.5, L) / speed
print("n", len(r), "L", L, "speed px/s", speed, "median step", np.median(step), "median dt", np.median(dt),
      "pairs", len(pairs), "far", far.sum(), "t range", t.min(), t.max())
