"""The z feedback loop's finite bandwidth: what the AFM records follows the surface late.

The height an AFM records is the z actuator's position under its own feedback loop, which
follows the surface with a finite bandwidth. afmscan models it as a first-order lag of
``z_bandwidth_Hz`` (default 1 kHz) on the height the tip meets along its path, sample by
sample, starting settled at the first sample (the tip has been engaged and has dwelt
before recording). A fast raster therefore blurs steps along the fast axis, as a real one
does; slow μ-paths barely notice.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from .._shared.kernels import kernel_module

__all__ = ["z_follow"]


def z_follow(heights_m, Ts_s, z_bandwidth_Hz, initial_m=None, backend="numba"):
    """Recorded heights after the z loop: ``h_rec(k) = h_rec(k-1) + a (h(k) - h_rec(k-1))``.

    Parameters
    ----------
    heights_m : ndarray
        Surface height under the tip at each sample, in metres (any shape: read in C order
        as one trace, returned in the same shape).
    Ts_s : float
    z_bandwidth_Hz : float or None
        ``None`` or ``inf``: an ideal loop (heights returned unchanged).
    initial_m : float, optional
        The recorded height just before the first sample (to continue a trace cut into
        blocks: pass the last output of the previous block). Default: settled on the
        first sample.
    backend : {"numba", "numpy"}
        The kernel (:mod:`afmscan.sim._zloop_kernel`) or its twin.
    """
    h = np.asarray(heights_m, float)
    if z_bandwidth_Hz is None or not np.isfinite(z_bandwidth_Hz) or h.size == 0:
        return h
    if not z_bandwidth_Hz > 0:
        raise InputError("the z bandwidth must be positive")
    a = 1.0 - np.exp(-2 * np.pi * z_bandwidth_Hz * Ts_s)
    prev = float(h.reshape(-1)[0] if initial_m is None else initial_m)
    first_order_lag = kernel_module(__package__, "zloop", backend).first_order_lag
    return first_order_lag(np.ascontiguousarray(h.reshape(-1)), float(a), prev).reshape(h.shape)
