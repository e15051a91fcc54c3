"""``afmscan bench image``: where the main job's wall time goes, on a first run and warm.

Each run is a fresh process, ``afmscan image SPECIMEN --json``, exactly as a user starts it. The
first run gets empty numba and afmscan caches (``NUMBA_CACHE_DIR``, ``AFMSCAN_CACHE_DIR`` in a
temporary folder: every kernel compiles, the inverse-optimal weights are solved); the warm runs
reuse them. The phases come from the run's own report (``wall_time_s``: read, design, plan, scan,
reconstruct, raster, write); *startup* is the rest of the process's wall time (Python, imports,
option parsing, the report on stdout). ``afmscan --help`` is timed too. The figure to beat is the
simulated scan itself: how many times faster than the scan it simulates the run is.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from .._shared.errors import InputError

__all__ = ["bench_image", "default_specimen", "PHASES"]

#: Phases of the table, in order (``startup`` and ``total`` are measured outside the run).
#: ``raster`` is the equal-time raster's own wall time, which runs in a thread beside the
#: reconstruction; ``raster_wait`` is what it adds after the reconstruction (on the critical
#: path); ``reference_raster`` (the instrument's 1 Hz reference, :mod:`afmscan.imaging.as_instrument`)
#: likewise runs in a thread of its own, and ``score`` is the scoring against it. The phases other
#: than ``raster`` and ``reference_raster`` add up to ``total``.
PHASES = ("startup", "read", "design", "plan", "scan", "reconstruct", "raster", "raster_wait", "reference_raster",
          "score", "write", "total")

_CLI = "from afmscan.cli import main; main()"


def _run(args, env, timeout_s):
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", _CLI, *args], env=env, capture_output=True, text=True,
                       timeout=timeout_s)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"afmscan {' '.join(args)} failed: {p.stderr.strip().splitlines()[-1:]}")
    return wall, p.stdout


def default_specimen():
    """The shipped 512² sample of the main job (``samples/cs20ng_5um.png`` of a source checkout)."""
    return os.path.join(os.path.dirname(__file__), "..", "..", "..", "samples", "cs20ng_5um.png")


def bench_image(specimen=None, runs=3, extra_args=(), timeout_s=900, progress=None):
    """Time ``afmscan image`` on ``specimen``: one first run and ``runs`` warm runs.

    Parameters
    ----------
    specimen : str, optional
        A height-map file; default :func:`default_specimen`.
    runs : int
        Warm runs (medians are reported).
    extra_args : sequence of str
        More options for ``afmscan image`` (e.g. ``["--recon", "wbp"]``).

    Returns
    -------
    dict
        ``first`` and ``warm`` (median) phase tables in seconds, ``warm_runs`` (every warm
        run), ``help_s`` (median of 5 ``afmscan --help``), ``simulated_s`` (the scan's own
        duration), ``speed_vs_scan`` (simulated seconds per wall second, warm), the report's
        reconstruction method and PSNR.
    """
    if specimen is None:
        specimen = default_specimen()
    if not os.path.isfile(specimen):
        raise InputError(f"SPECIMEN {specimen}: no such file (give a height map, e.g. samples/cs20ng_5um.png)")
    say = progress or (lambda msg: None)
    with tempfile.TemporaryDirectory(prefix="afmscan-bench-image-") as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": os.path.join(tmp, "numba"),
               "AFMSCAN_CACHE_DIR": os.path.join(tmp, "cache"), "MPLBACKEND": "Agg"}
        tables = []
        report = None
        for i in range(int(runs) + 1):
            say("first run (empty caches)" if i == 0 else f"warm run {i} of {runs}")
            args = ["image", os.fspath(specimen), "--out", os.path.join(tmp, f"run{i}"), "--no-progress",
                    "--json", *extra_args]
            wall, out = _run(args, env, timeout_s)
            report = json.loads(out)
            w = report["wall_time_s"]
            inside = sum(w.get(k, 0.0) for k in ("read", "write")) + w["total"]
            row = {k: float(w.get(k, 0.0)) for k in PHASES if k not in ("startup", "total")}
            row["startup"] = wall - inside
            row["total"] = wall
            tables.append(row)
        say("afmscan --help")
        helps = [_run(["--help"], env, 60)[0] for _ in range(5)]
    warm = {k: float(np.median([t[k] for t in tables[1:]])) for k in PHASES}
    simulated = float(report["times_s"]["total"])
    return {"specimen": os.fspath(specimen), "args": list(extra_args), "first": tables[0], "warm": warm,
            "warm_runs": tables[1:], "help_s": float(np.median(helps)), "simulated_s": simulated,
            "speed_vs_scan": simulated / warm["total"],
            "reconstruction": {k: report["reconstruction"].get(k) for k in ("method", "psnr_db", "ssim")},
            "targets": {"warm <= 5 s": warm["total"] <= 5.0, "first run <= 10 s": tables[0]["total"] <= 10.0,
                        "--help <= 0.2 s": float(np.median(helps)) <= 0.2}}
