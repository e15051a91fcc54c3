"""Progress bars of the simulations (tqdm on stderr), and what a first run says while it compiles.

On a first run the closed-loop kernels compile (numba, ~5 s) inside the first target or path
chunk, so a plain bar would report one target in 5 s and an ETA of hours. :func:`scan_bar`
says instead what is going on (``scan: compiling kernels, once, ~5 s``, no ETA) until the first
update, then restarts its clock and shows the usual bar.
"""

from __future__ import annotations

from .._shared.kernels import kernels_cached
from tqdm import tqdm

__all__ = ["scan_bar", "SCAN_KERNELS", "SCAN_COMPILE_S"]

#: The numba modules that a scan or a raster runs (compiled on a first run).
SCAN_KERNELS = ("afmscan.sim._loop_kernel", "afmscan.sim._zloop_kernel")

#: Their first-run compile time, seconds, as measured (docs/performance.md: the closed-loop
#: kernel's ~5 s is the first run's critical path).
SCAN_COMPILE_S = 5


class _CompilingBar:
    """A tqdm bar that shows what compiles until its first update, then restarts its clock."""

    def __init__(self, bar, desc):
        self._bar = bar
        self._desc = desc
        self._first = True

    def update(self, n=1):
        if self._first:
            self._first = False
            total = self._bar.total
            self._bar.bar_format = None
            self._bar.set_description(self._desc, refresh=False)
            self._bar.reset(total)          # the rate and ETA count from here, not from the compile
        self._bar.update(n)

    def close(self):
        self._bar.close()

    def __getattr__(self, name):
        return getattr(self._bar, name)


def scan_bar(total, desc, unit, unit_scale=False):
    """A progress bar (tqdm, stderr, not left behind) for a simulation of ``total`` ``unit``.

    If the closed-loop kernels are not in numba's cache yet, the bar first reads
    ``"<desc>: compiling kernels, once, ~5 s"`` with the elapsed time and no ETA.
    """
    if kernels_cached(SCAN_KERNELS):
        return tqdm(total=total, desc=desc, unit=unit, unit_scale=unit_scale, leave=False)
    bar = tqdm(total=total, desc=f"{desc}: compiling kernels, once, ~{SCAN_COMPILE_S} s", unit=unit,
               unit_scale=unit_scale, leave=False, bar_format="{desc} ({elapsed})")
    return _CompilingBar(bar, desc)
