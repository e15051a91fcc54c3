"""First runs: compile kernels in a second process, ahead of the stage that needs them.

On a first run (numba's cache empty, or stale after an update) every kernel compiles when it is
first called, one after the other on one core. :func:`start_warmup` compiles the kernels of
chosen stages in a child process, in the order the job needs them, and the job waits for a
stage's line on the child's stdout (:meth:`Warmup.wait`) rather than compile the same kernels a
second time. The imaging job asks for the reconstruction's stage only: those kernels compile on
the other core while the job compiles and runs the scan. For the ordering and closed-loop
kernels the child, which starts after the job's imports and needs as long for its own, is no
sooner than the job itself (measured, docs/performance.md). The child compiles a stage by
running it on a small synthetic problem with the same argument types as the job; a test checks
that the job then loads every kernel from the cache. Numba writes its cache files whole
(temporary name, then rename), so two processes never corrupt them.

Nothing is started when the stage's kernels are cached (the usual case), when
``AFMSCAN_NO_WARMUP=1``, or on a single-core machine. If the child fails or is slow, the job
compiles for itself as before.
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time

from .._shared.kernels import kernels_cached as _kernels_cached
from ..control import design_controller, MPCConfig
from ..plan.planner import plan_pattern
from ..recon.api import reconstruct
from ..sim.closed_loop import run_arrays
from ..sim.packing import initial_state, pack_loop
from ..sim.z_feedback import z_follow
from ..stage import npxy100a
from ..stage.truth import truth_plant
import glob
import numpy as np

__all__ = ["STAGES", "Warmup", "kernels_cached", "start_warmup", "start_early_scan_warmup", "stop_warmup",
           "compile_recon_kernels"]

#: The stages, in the order the imaging job reaches them, and the numba modules of each.
STAGES = {
    "plan": ("afmscan.plan._ordering_kernel",),
    "scan": ("afmscan.sim._loop_kernel", "afmscan.sim._zloop_kernel"),
    "recon": ("afmscan.recon._tps_kernel", "afmscan.recon._fista_kernel", "afmscan.recon._admm_kernel"),
}


def kernels_cached(stage):
    """True if every kernel of ``stage`` (a key of :data:`STAGES`) has a current cache entry
    (:func:`afmscan._shared.kernels.kernels_cached`)."""
    return _kernels_cached(STAGES[stage])


class Warmup:
    """The child process of :func:`start_warmup` and the stages it has finished."""

    def __init__(self, child, stages):
        self.child = child
        self.stages = tuple(stages)
        self.done = set()
        self._buf = b""

    def wait(self, stage, timeout_s=300.0):
        """Block until the child has compiled ``stage`` (True), or has ended or failed (False).

        A stage the child was not asked to compile returns True at once.
        """
        if stage not in self.stages or stage in self.done:
            return True
        fd = self.child.stdout.fileno()
        end = time.monotonic() + timeout_s
        while stage not in self.done:
            left = end - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                return False
            chunk = os.read(fd, 4096)
            if not chunk:                 # the child ended without reporting the stage
                return False
            self._buf += chunk
            *lines, self._buf = self._buf.split(b"\n")
            self.done.update(line.decode(errors="replace").strip() for line in lines)
        return True


def _looks_cached(module_names):
    """A cheap guess, without importing numba or the kernels: does every kernel module have
    numba cache index files (``<module>.<function>-*.nbi``) where numba keeps them? (True may be
    stale: then the job compiles for itself, as without a warm-up.)"""
    base = os.environ.get("NUMBA_CACHE_DIR")
    for name in module_names:
        path = os.path.join(os.path.dirname(os.path.dirname(__file__)), *name.split(".")[1:]) + ".py"
        stem = os.path.basename(path)[:-3]
        where = (glob.glob(os.path.join(base, "**", f"{stem}.*.nbi"), recursive=True) if base
                 else glob.glob(os.path.join(os.path.dirname(path), "__pycache__", f"{stem}.*.nbi")))
        if not where:
            return False
    return True


def _switched_off():
    """No warm-up with ``AFMSCAN_NO_WARMUP=1`` or on a single core."""
    return os.environ.get("AFMSCAN_NO_WARMUP", "").strip() in ("1", "true", "yes") or (os.cpu_count() or 1) < 2


def _spawn(method, stages):
    """The child compiling ``stages`` (a :class:`Warmup`), or None if it cannot be started."""
    try:
        child = subprocess.Popen(
            [sys.executable, "-c", "import sys; from afmscan.imaging.warmup import _compile; "
             "_compile(sys.argv[1], sys.argv[2:])", str(method), *stages],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            env={**os.environ, "AFMSCAN_NO_WARMUP": "1"})
    except OSError:
        return None
    return Warmup(child, stages)


def start_early_scan_warmup():
    """On a first run, start compiling the closed-loop kernels in a child before the job's imports.

    The scan's kernels take the longest to compile (~7 s here), and they are the job's critical
    path; started from the command line before the job imports anything heavy, the child
    compiles them while this process imports, reads, designs, plans (compiling the ordering
    kernel) and compiles the reconstruction's kernels itself (:func:`afmscan.imaging.job.image_file`
    does that while it waits). Nothing is started when they look cached
    (:func:`_looks_cached`), when ``AFMSCAN_NO_WARMUP=1`` or on one core.

    Returns
    -------
    Warmup or None
    """
    if _switched_off() or _looks_cached(STAGES["scan"]):
        return None
    return _spawn("-", ["scan"])


def start_warmup(method, stages=tuple(STAGES)):
    """Start compiling the kernels of the uncached ``stages`` in a child process.

    Parameters
    ----------
    method : str
        The reconstruction method of the job (its kernels are the ``recon`` stage's).
    stages : sequence of str
        Keys of :data:`STAGES`, compiled in the order of :data:`STAGES`.

    Returns
    -------
    Warmup or None
        None if nothing was started (everything cached, switched off, one core).
    """
    if _switched_off():
        return None
    todo = [s for s in STAGES if s in stages and not kernels_cached(s)]
    return _spawn(method, todo) if todo else None


def stop_warmup(warm, timeout_s=0.2):
    """Wait up to ``timeout_s`` for the child, then end it (its work is only a cache, and once the
    job is done a child still compiling is redundant)."""
    if warm is None:
        return
    child = warm.child
    try:
        child.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        child.terminate()
        try:
            child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
    if child.stdout is not None:
        child.stdout.close()


def _compile_plan():
    plan_pattern((64, 64), (1e-6, 1e-6), "mupath", 0.1, 0)


def _compile_scan():
    model = npxy100a()
    # the output weighting: the same kernel arguments as the inverse-optimal design, no SDP
    ctrl = design_controller(model, MPCConfig.for_weighting("output"))
    arrays = pack_loop(ctrl, truth_plant(model), "mpc")
    state = initial_state(arrays)
    z = np.zeros((8, 2))
    run_arrays(arrays, state, z, z, z, stop_bound_V=np.ones(2), stop_hold=2, sensor_gain=np.ones((8, 2)))
    z_follow(np.zeros(8), model.Ts_s, 1000.0)
    z_follow(np.zeros(8), model.Ts_s, 1000.0, descent_max_m_per_s=1e-5)      # a profile's parachuting loop


def compile_recon_kernels(method):
    """Compile the reconstruction kernels ``method`` uses, in this process (a job waiting for a
    child's scan kernels spends that time so); nothing if they are cached."""
    if not kernels_cached("recon"):
        _compile_recon(method)


def _compile_recon(method):
    """Reconstruct a small synthetic μ-path-like sample set with ``method`` (off-grid positions,
    float64 arrays in acquisition order, as :func:`afmscan.imaging.run.image_specimen` passes);
    ``method=None``: with each method that has kernels of its own, so that every kernel of the
    stage is cached (``auto`` runs only the candidates its gates let through)."""
    rng = np.random.default_rng(0)
    n = 64
    yy, xx = np.mgrid[0:n, 0:n]
    z = 1e-8 * ((np.sin(xx / 3.0) > 0) ^ (np.sin(yy / 4.0) > 0)) + 1e-10 * xx
    rows, cols = [], []
    for r in rng.choice(n, size=16, replace=False):
        c0 = int(rng.integers(0, n - 12))
        cols.append(np.linspace(c0, c0 + 11, 40) + rng.normal(0, 0.02, 40))
        rows.append(np.full(40, float(r)) + rng.normal(0, 0.02, 40))
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    h = z[np.clip(np.rint(rows).astype(int), 0, n - 1), np.clip(np.rint(cols).astype(int), 0, n - 1)]
    for m in ((method,) if method is not None else ("tps", "wbp", "bp-tv", "tv")):
        reconstruct(h, rows, cols, (n, n), method=m, return_info=True)


def _compile(method, stages):
    """The child: compile each stage in turn and say so on stdout, one line per stage."""
    for stage in STAGES:
        if stage in stages:
            if stage == "recon":
                _compile_recon(method)
            else:
                {"plan": _compile_plan, "scan": _compile_scan}[stage]()
            sys.stdout.write(stage + "\n")
            sys.stdout.flush()
    if "recon" in stages:              # after the job has what it needs: the other methods' kernels
        _compile_recon(None)
