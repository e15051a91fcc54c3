"""The reference raster an instrument scores against: a slow raster on the same instrument.

The seed authors score every sub-sampled image against a 1 Hz raster of the same area taken on
the same instrument (trace only, binned on the x sensor). That raster is no ground truth: it has
the instrument's z errors (tip, z loop, coloured noise, the sample frame's z drift over its
512 s), which is why raster against raster repeats only to 22.5-25 dB.

At 1 Hz the stage's x-y errors do not matter to that image: the MPC lags the 10 µm/s trace by a
constant ~20 nm, and the image is binned by the *measured* position, which is the true one plus
the sensor's 1 nm noise. So the reference is simulated kinematically: the tip moves exactly
along each row at the trace speed, the sensor reads its position with the truth plant's sensor
noise, and the heights go through the full z model of the instrument (tip, z loop, white and
coloured noise, z drift). That is far cheaper than the closed loop (12.8 million samples at
512² and 1 Hz, measured here: 0.5 s for the ideal instrument and 1.0 s for ``npxy100a-2019``,
against 41 s for the closed-loop raster on a loaded machine), which is what lets every imaging
run carry one. The
closed-loop raster (:func:`afmscan.sim.raster.simulate_raster`) stays the model of every raster
whose speed matters (the equal-time raster, the fast rasters of ``afmscan bench twin``);
``tests/sim/test_reference_raster.py`` checks that the two agree at 1 Hz.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .._shared.errors import InputError
from .specimens import tip_dilate
from .z_errors import IDEAL, ZErrorStreams
from .z_feedback import z_follow
from .scan import ScanTiming

__all__ = ["simulate_reference_raster", "REFERENCE_LINE_RATE_HZ"]

#: The seed authors' reference: a 1 Hz raster.
REFERENCE_LINE_RATE_HZ = 1.0

#: Rows simulated per numpy call.
_BLOCK_ROWS = 32


def simulate_reference_raster(specimen_z_m, size_m, Ts_s, line_rate_Hz=REFERENCE_LINE_RATE_HZ, *, timing=None,
                              z_errors=None, sensor_noise_m_rms=1e-9, seed=0, start_s=0.0, cancel=None):
    """Image of a slow raster of ``specimen_z_m`` on an instrument (metres; module docstring).

    Parameters
    ----------
    specimen_z_m : ndarray (rows, cols)
    size_m : (float, float)
        Physical (width, height).
    Ts_s : float
        The stage's sample period.
    line_rate_Hz : float
        Lines per second (trace and retrace); the trace's samples are recorded.
    timing : ScanTiming, optional
        The instrument's z loop (``z_bandwidth_Hz``, ``z_descent_max_m_per_s``) and white noise (``height_noise_m_rms``);
        default ``ScanTiming()``.
    z_errors : ZErrors, optional
        The instrument's height errors (default none). Per-path artefacts do not apply: the
        raster never lifts the tip.
    sensor_noise_m_rms : float
        The x sensor's noise (what bins the samples).
    seed : int
    start_s : float
        The instrument's clock at the first line (the z drift's time).
    cancel : threading.Event, optional
        Checked every line; once set, the simulation stops and returns None (it runs in a
        thread beside the reconstruction).

    Returns
    -------
    ndarray (rows, cols), or None if cancelled
        Heights in metres, every pixel the mean of the trace samples the sensor put in it (a
        pixel no sample reached takes its row's interpolation).
    """
    tm = timing or ScanTiming()
    ze = IDEAL if z_errors is None else z_errors
    z = np.asarray(specimen_z_m, float)
    if z.ndim != 2 or min(z.shape) < 2:
        raise InputError("the specimen must be an image of at least 2 x 2 pixels")
    if not line_rate_Hz > 0:
        raise InputError("the reference raster's line rate must be positive")
    h, w = z.shape
    dx, dy = size_m[0] / w, size_m[1] / h
    n_line = int(round(1.0 / line_rate_Hz / Ts_s))
    n_tr = n_line // 2
    if n_tr < 2:
        raise InputError(f"line rate {line_rate_Hz:g} Hz leaves fewer than 2 samples per trace")
    if ze.tip_radius_m:
        z = tip_dilate(z, (dy, dx), ze.tip_radius_m)
    zs = ZErrorStreams(ze, Ts_s, [seed, 17])
    rng = np.random.default_rng([seed, 18])
    cols_true = np.linspace(0.0, w - 1.0, n_tr)
    grid = np.arange(w, dtype=float)
    drift_on = bool(ze.z_drift_m_per_s or ze.z_drift_random_walk_m_per_sqrt_s)
    img = np.empty((h, w))
    k = np.arange(n_tr)
    # rows in blocks: one numpy call per block instead of per row (the raster runs in a thread
    # beside the reconstruction, where per-row Python costs the GIL); the random streams run on
    # in the same order as row by row
    for r0 in range(0, h, _BLOCK_ROWS):
        if cancel is not None and cancel.is_set():
            return None
        rows = np.arange(r0, min(h, r0 + _BLOCK_ROWS))
        nb = len(rows)
        t = start_s + (rows[:, None] * n_line + k[None, :]) * Ts_s           # (nb, n_tr)
        r_q = np.broadcast_to(rows[:, None].astype(float), (nb, n_tr))
        c_q = np.broadcast_to(cols_true[None, :], (nb, n_tr))
        if ze.lateral_drift:           # the tip drifts over the sample: it is off the row and column
            d = zs.xy_drift(t.ravel()).reshape(nb, n_tr, 2)
            r_q, c_q = r_q + d[..., 1] / dy, c_q + d[..., 0] / dx
        # the surface under the tip, bilinear, edges held: as the scan and the raster take it
        surface = ndimage.map_coordinates(z, [r_q.ravel(), c_q.ravel()], order=1, mode="nearest").reshape(nb, n_tr)
        hgt = np.empty_like(surface)
        for i in range(nb):            # each trace starts with the z loop settled, as a raster's does
            hgt[i] = z_follow(surface[i], Ts_s, tm.z_bandwidth_Hz, descent_max_m_per_s=tm.z_descent_max_m_per_s)
        if tm.height_noise_m_rms:
            hgt += rng.standard_normal((nb, n_tr)) * tm.height_noise_m_rms
        if ze.coloured_noise:          # the noise runs on through the retrace
            hgt += zs.noise(nb * n_line).reshape(nb, n_line)[:, :n_tr]
        if drift_on:
            hgt += zs.drift(t.ravel()).reshape(nb, n_tr)
        cols_meas = cols_true[None, :] + rng.standard_normal((nb, n_tr)) * (sensor_noise_m_rms / dx)
        ci = np.clip(np.rint(cols_meas).astype(np.int64), 0, w - 1)
        flat = (np.arange(nb)[:, None] * w + ci).ravel()
        cnt = np.bincount(flat, minlength=nb * w).reshape(nb, w)
        acc = np.bincount(flat, weights=hgt.ravel(), minlength=nb * w).reshape(nb, w)
        block = acc / np.maximum(cnt, 1)
        for i in np.flatnonzero((cnt == 0).any(axis=1)):       # a pixel no sample reached (a coarse trace)
            ok = cnt[i] > 0
            block[i, ~ok] = np.interp(grid[~ok], grid[ok], block[i, ok])
        img[rows] = block
    return img
