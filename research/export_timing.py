"""Issue 19's closing figures: replay errors, operation count and the C step's time per sample
against the numba kernels, measured in one run (run with OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1).

    python research/export_timing.py [--rounds 5]

Each round runs afmscan export's verification (:func:`afmscan.export.verify.verify_export`) of
the default design in float and in Q3.28, which measures the C (CPU time, clock()) and the numba
peers (process_time) in the same process; the table gives the median over the rounds of each
time and of each ratio. Also: the same sources at -O3 -march=native, and instructions per call
counted by valgrind's callgrind where valgrind is installed (not load-dependent).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import tempfile

import numpy as np

from afmscan.control import design_controller
from afmscan.export.cost import operation_count
from afmscan.export.job import render_export
from afmscan.export.verify import (CFLAGS, build_export, closed_loop_log, run_replay, verification_setpoints,
                                   verify_export)
from afmscan.stage import npxy100a


def _callgrind(exe, mode, rows_text, fn):
    out = tempfile.mktemp(suffix=".cg")
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", exe, mode],
                   input=rows_text, capture_output=True, text=True, check=True)
    ann = subprocess.run(["callgrind_annotate", "--inclusive=yes", out], capture_output=True, text=True).stdout
    for line in ann.splitlines():
        if re.search(rf"\b{fn}\b", line) and "[" not in line.split(fn)[0][-3:]:
            return int(line.split()[0].replace(",", ""))
    return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=40)
    args = ap.parse_args()
    ctrl = design_controller(npxy100a())
    rows = {}
    for fixed in (None, "Q3.28"):
        files, t = render_export(ctrl, fixed)
        runs = [verify_export(ctrl, files, t, repeat=args.repeat) for _ in range(args.rounds)]
        key = fixed or "float"
        rows[key] = {"checks": {k: v for k, v in runs[0].items() if k != "timing"},
                     "timing_median": {k: float(np.median([r["timing"][k] for r in runs]))
                                       for k in runs[0]["timing"] if isinstance(runs[0]["timing"][k], float)},
                     "timing_min_max": {k: [float(min(r["timing"][k] for r in runs)), float(max(r["timing"][k] for r in runs))]
                                        for k in runs[0]["timing"] if isinstance(runs[0]["timing"][k], float)}}
        # -O3 -march=native, and instruction counts
        log = closed_loop_log(ctrl, verification_setpoints(ctrl.model))
        qp = np.hstack([log["xi_e"], log["U0"]])
        st = np.hstack([log["y"], log["r"]])
        with tempfile.TemporaryDirectory() as d:
            src = {k: v for k, v in files.items() if k.endswith((".c", ".h"))}
            exe = build_export(src, d, flags=CFLAGS[:-1] + ("-O3", "-march=native"))
            rows[key]["native_us"] = {
                "fgm": float(np.median([run_replay(exe, "fgm", qp, args.repeat)[1] for _ in range(3)]) * 1e6),
                "step": float(np.median([run_replay(exe, "step", st, args.repeat)[1] for _ in range(3)]) * 1e6)}
            if shutil.which("valgrind"):
                exe2 = build_export(src, d, flags=CFLAGS)
                n = 200
                qtxt = "\n".join(" ".join(repr(float(v)) for v in r) for r in qp[:n]) + "\n"
                stxt = "\n".join(" ".join(repr(float(v)) for v in r) for r in st[:n]) + "\n"
                fi = _callgrind(exe2, "fgm", qtxt, "afmscan_fgm")
                si = _callgrind(exe2, "step", stxt, "afmscan_step")
                rows[key]["instructions_per_call_O2"] = {"fgm": fi / n if fi else None, "step": si / n if si else None}
    rows["operations"] = operation_count(render_export(ctrl)[1])
    print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
