"""Reachable fraction of every continuous path on a grid (the ends of its density range).

python research/path_ranges.py [ROWS] [SIZE_UM]    (default 256 5): the table of docs/patterns.md.
Sampled at 100 um/s (0.2 px per 40 us sample on 256 px over 5 um, as fine as any slower speed).
"""
import sys

import afmscan.plan.paths as P

n = int(sys.argv[1]) if len(sys.argv) > 1 else 256
size = float(sys.argv[2]) * 1e-6 if len(sys.argv) > 2 else 5e-6
shape = (n, n)
f = P.Field(shape, (size, size))
for pat in P.CONTINUOUS_PATTERNS:
    build, (lo, hi), name, to_param, note = P._make(pat, f, {})
    out = []
    for d in (lo, hi):
        pieces = build(to_param(d))
        m = P.visited_mask(P._sample(pieces, 100e-6, 40e-6), shape, (size, size))
        out.append((m.mean(), to_param(d), P.timing_length(pieces) / (n * f.W)))
    print(f"{pat:14s} {out[0][0]:.4f} ({name} {out[0][1]:.3g}) .. {out[1][0]:.4f} ({name} {out[1][1]:.3g}, "
          f"{out[1][2]:.2f} raster lengths)")
