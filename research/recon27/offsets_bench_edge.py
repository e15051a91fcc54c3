"""``afmscan bench offsets`` with the joint estimator's edge-aware reweighting on (issue 27, per-path offsets).

    python research/recon27/offsets_bench_edge.py '{"n_irls": 2, "edge_k": 1.0, "edge_floor": 0.1, "edge_mode": "along"}' \
        PTO,gold111_stm_Z 0.1 0,1,2

The options set ``afmscan.recon.path_offsets.JOINT_EDGE`` (see ``_joint``); then the maps, the fraction and
the seeds of the bench at 256².
"""

from __future__ import annotations

import json
import sys

from afmscan.bench.offsets_bench import format_offsets_table, run_offsets_bench
from afmscan.recon import path_offsets as po


def main(edge, maps, fraction, seeds):
    po.JOINT_EDGE = json.loads(edge)
    res = run_offsets_bench(maps=maps.split(","), fraction=float(fraction), seeds=[int(x) for x in seeds.split(",")])
    print(format_offsets_table(res))


if __name__ == "__main__":
    main(*sys.argv[1:5])
