"""First runs: compile the reconstruction's kernels in a second process while the scan runs.

On a first run (numba's cache empty, or stale after an update) every kernel compiles when it is
first called, one after the other: the closed loop's while the scan starts, the reconstruction's
only when the scan is over, ~5 s later. The reconstruction's kernels do not depend on the scan,
so :func:`start_recon_warmup` compiles them in a child process (a reconstruction of a small
synthetic sample set with the same method and the same argument types) on the machine's other
core; the main process then finds them in numba's cache. Numba writes its cache files whole
(temporary name, then rename), so two processes compiling the same function never corrupt it.
Nothing is started when the kernels are already cached, when ``AFMSCAN_NO_WARMUP=1``, or on a
single-core machine.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["recon_kernels_cached", "start_recon_warmup", "stop_warmup"]

#: The reconstruction's numba modules (each ``_<topic>_kernel.py`` of :mod:`afmscan.recon`).
_RECON_KERNEL_MODULES = ("afmscan.recon._tps_kernel", "afmscan.recon._fista_kernel", "afmscan.recon._admm_kernel")


def _dispatchers(module_names):
    import importlib

    from numba.core.registry import CPUDispatcher

    for name in module_names:
        mod = importlib.import_module(name)
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher) and obj.__module__ == name:
                yield obj


def recon_kernels_cached():
    """True if every reconstruction kernel has a current entry in numba's cache.

    Reads numba's cache index of each kernel (``FunctionCache``'s index file, which numba
    itself checks against the source file's time stamp); an unreadable or private API change
    counts as cached, so that nothing is started when in doubt.
    """
    try:
        for disp in _dispatchers(_RECON_KERNEL_MODULES):
            if not disp._cache._cache_file._load_index():
                return False
    except Exception:                # numba's private cache API moved: assume cached
        return True
    return True


def start_recon_warmup(method):
    """Start compiling ``method``'s kernels in a child process if they are not cached.

    Returns
    -------
    subprocess.Popen or None
        The child (pass it to :func:`stop_warmup`), or None if nothing was started.
    """
    if os.environ.get("AFMSCAN_NO_WARMUP", "").strip() in ("1", "true", "yes"):
        return None
    if (os.cpu_count() or 1) < 2 or recon_kernels_cached():
        return None
    try:
        return subprocess.Popen([sys.executable, "-c", "import sys; from afmscan.imaging.warmup import _compile; "
                                 "_compile(sys.argv[1])", str(method)],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                env={**os.environ, "AFMSCAN_NO_WARMUP": "1"})
    except OSError:
        return None


def stop_warmup(child, timeout_s=0.2):
    """Wait up to ``timeout_s`` for the child, then end it (its work is only a cache, and once
    the main process has reconstructed, a child still compiling is redundant)."""
    if child is None:
        return
    try:
        child.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        child.terminate()
        try:
            child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def _compile(method):
    """Reconstruct a small synthetic μ-path-like sample set with ``method`` (off-grid positions,
    float64 arrays in acquisition order, as :func:`afmscan.imaging.run.image_specimen` passes)."""
    import numpy as np

    from ..recon.api import reconstruct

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
    reconstruct(h, rows, cols, (n, n), method=method, return_info=True)
