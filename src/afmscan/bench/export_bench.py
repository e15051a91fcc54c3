"""``afmscan bench export``: the exported C controller against afmscan's numba kernels, in one run.

For the default design (or a given one), in float and in fixed point (Q3.28, afmscan's 32-bit
design): the replay errors of the C FGM step and the C controller step against afmscan's own
closed loop, and their time per call against the numba kernels measured in the same process
(medians over ``rounds``; CPU time, so a busy machine moves both sides alike). Also the same C
at ``-O3 -march=native``, and the instructions per call counted by valgrind's callgrind where
valgrind is installed (independent of the machine's load).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile

import numpy as np

from ..export.cost import operation_count
from ..export.job import render_export
from ..export.verify import (CFLAGS, build_export, closed_loop_log, run_replay, verification_setpoints,
                             verify_export)

__all__ = ["bench_export"]


def _callgrind(exe, mode, rows_text, fn):
    with tempfile.TemporaryDirectory() as d:
        out = f"{d}/cg.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", exe, mode],
                       input=rows_text, capture_output=True, text=True, check=True)
        ann = subprocess.run(["callgrind_annotate", "--inclusive=yes", out], capture_output=True, text=True).stdout
    for line in ann.splitlines():
        if re.search(rf"\b{fn}\b", line) and "[" not in line.split(fn)[0][-3:]:
            return int(line.split()[0].replace(",", ""))
    return None


def bench_export(controller, rounds=5, repeat=40, fixed_formats=(None, "Q3.28"), progress=None):
    """Replay errors and time per call of the exported C, against the numba kernels.

    Returns
    -------
    dict
        Per format (``"float"``, ``"Q3.28"``): ``checks`` (replay errors), ``timing_median`` and
        ``timing_min_max`` (µs and C/numba ratios over ``rounds``), ``native_us`` (``-O3
        -march=native``) and ``instructions_per_call_O2``; ``operations`` (multiply-adds per sample).
    """
    say = progress or (lambda msg: None)
    rows = {}
    for fixed in fixed_formats:
        key = fixed or "float"
        say(f"{key}: {rounds} rounds of compile, replay and timing")
        files, t = render_export(controller, fixed)
        runs = [verify_export(controller, files, t, repeat=repeat) for _ in range(rounds)]
        floats = [k for k in runs[0]["timing"] if isinstance(runs[0]["timing"][k], float)]
        rows[key] = {"checks": {k: v for k, v in runs[0].items() if k != "timing"},
                     "timing_median": {k: float(np.median([r["timing"][k] for r in runs])) for k in floats},
                     "timing_min_max": {k: [float(min(r["timing"][k] for r in runs)),
                                            float(max(r["timing"][k] for r in runs))] for k in floats}}
        log = closed_loop_log(controller, verification_setpoints(controller.model))
        qp = np.hstack([log["xi_e"], log["U0"]])
        st = np.hstack([log["y"], log["r"]])
        with tempfile.TemporaryDirectory() as d:
            src = {k: v for k, v in files.items() if k.endswith((".c", ".h"))}
            exe = build_export(src, d, flags=CFLAGS[:-1] + ("-O3", "-march=native"))
            rows[key]["native_us"] = {
                "fgm": float(np.median([run_replay(exe, "fgm", qp, repeat)[1] for _ in range(3)]) * 1e6),
                "step": float(np.median([run_replay(exe, "step", st, repeat)[1] for _ in range(3)]) * 1e6)}
            if shutil.which("valgrind") and shutil.which("callgrind_annotate"):
                say(f"{key}: instruction counts (callgrind)")
                exe2 = build_export(src, d, flags=CFLAGS)
                n = 200
                qtxt = "\n".join(" ".join(repr(float(v)) for v in r) for r in qp[:n]) + "\n"
                stxt = "\n".join(" ".join(repr(float(v)) for v in r) for r in st[:n]) + "\n"
                fi = _callgrind(exe2, "fgm", qtxt, "afmscan_fgm")
                si = _callgrind(exe2, "step", stxt, "afmscan_step")
                rows[key]["instructions_per_call_O2"] = {"fgm": fi / n if fi else None, "step": si / n if si else None}
    rows["operations"] = operation_count(render_export(controller)[1])
    return rows
