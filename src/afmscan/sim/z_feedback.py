"""The z feedback loop's finite bandwidth: what the AFM records follows the surface late.

The height an AFM records is the z actuator's position under its own feedback loop, which
follows the surface with a finite bandwidth. afmscan models it as a first-order lag of
``z_bandwidth_Hz`` (default 1 kHz) on the height the tip meets along its path, sample by
sample, starting settled at the first sample (the tip has been engaged and has dwelt
before recording). A fast raster therefore blurs steps along the fast axis, as a real one
does; slow μ-paths barely notice.

In amplitude modulation the loop's error saturates where the surface falls away faster than
the loop follows (the cantilever swings at its free amplitude: "parachuting"), so the tip
comes down at a bounded rate while it still climbs at the loop's speed. ``descent_max_m_per_s``
bounds the fall of the recorded height per second (None: a linear loop); it costs the fast
rasters the far walls of holes, as on the instrument.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from .._shared.kernels import kernel_module

__all__ = ["z_follow"]


def z_follow(heights_m, Ts_s, z_bandwidth_Hz, initial_m=None, backend="numba", descent_max_m_per_s=None):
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
    descent_max_m_per_s : float or None
        The fastest fall of the recorded height, metres per second (None or inf: no bound;
        the loop is linear and the result that of the plain lag, bit for bit).

    Examples
    --------
    A 20 nm step down followed at 465 Hz, sampled at 25 kHz, with and without a 10 µm/s
    bound on the fall (0.4 nm per sample):

    >>> step = np.r_[np.zeros(5), -20e-9 * np.ones(40)]
    >>> round(float(z_follow(step, 40e-6, 465.0)[10]) * 1e9, 1)
    -10.1
    >>> round(float(z_follow(step, 40e-6, 465.0, descent_max_m_per_s=10e-6)[10]) * 1e9, 1)
    -2.4
    """
    h = np.asarray(heights_m, float)
    if z_bandwidth_Hz is None or not np.isfinite(z_bandwidth_Hz) or h.size == 0:
        return h
    if not z_bandwidth_Hz > 0:
        raise InputError("the z bandwidth must be positive")
    a = 1.0 - np.exp(-2 * np.pi * z_bandwidth_Hz * Ts_s)
    prev = float(h.reshape(-1)[0] if initial_m is None else initial_m)
    kernels = kernel_module(__package__, "zloop", backend)
    flat = np.ascontiguousarray(h.reshape(-1))
    if descent_max_m_per_s is None or not np.isfinite(descent_max_m_per_s):
        return kernels.first_order_lag(flat, float(a), prev).reshape(h.shape)
    if not descent_max_m_per_s > 0:
        raise InputError("the z loop's fastest descent must be positive")
    return kernels.descent_limited_lag(flat, float(a), prev, float(descent_max_m_per_s * Ts_s)).reshape(h.shape)
