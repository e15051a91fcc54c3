"""Fitting an instrument's z drift and z noise from two consecutive rasters (``afmscan calibrate``).

Model: the sample's height in the tip's frame drifts by ``d(t) = r t + s W(t)`` (a linear rate
``r`` plus a random walk of intensity ``s``, ``W`` standard Brownian motion) and each pixel
carries AR(1) noise along the line (rms ``sigma``, lag-1 autocorrelation ``rho``). Two rasters
of the same area, the second started a frame later, see the same surface, so after integer
alignment their difference ``B - A`` holds only drift and noise:

* the per-line offset difference ``D_i`` (the mean of line i of ``B - A``) is the drift's
  increment over the interval between the two frames, ``T = rows * line_time`` (plus the
  aligned row shift): its mean over the lines estimates ``r T``; the sd of that estimate is
  ``s sqrt(2 / (3 T))`` (the increments overlap), reported as ``drift_rate_sd_m_per_s``;
* the random walk from the line-to-line changes of ``D``: ``Var(D_{i+1} - D_i)
  = 2 s^2 (line_time - tau / 3)`` (two rasters, line means over a trace of duration ``tau``),
  less the noise's share of the line means;
* the noise from the residual of ``B - A`` after a straight line per row: its lag-0 and lag-1
  covariances are matched exactly to those of the model (AR(1) plus the random walk within the
  line, both through the same per-line fit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from .instrument_score import align_integer, instrument_psnr_ssim
from .reference_level import _check_image, level_reference_raster
from scipy.optimize import brentq

__all__ = ["DriftFit", "fit_drift_and_noise", "simulate_raster_pair"]


@dataclass(frozen=True)
class DriftFit:
    """What :func:`fit_drift_and_noise` fitted (SI units in the names)."""

    drift_rate_m_per_s: float
    drift_rate_sd_m_per_s: float
    random_walk_m_per_sqrt_s: float
    noise_rms_m: float
    noise_lag1: float
    shift_px: tuple
    xy_shift_m: tuple
    frame_interval_s: float
    repeatability_psnr_db: float
    model_psnr_db: float

    @property
    def residual_db(self):
        """Model minus measured repeatability PSNR, dB."""
        return self.model_psnr_db - self.repeatability_psnr_db


def _ar1_noise(rng, shape, rms, rho):
    from scipy.signal import lfilter  # scipy.signal: ~0.5 s of import

    xi = rng.standard_normal(shape)
    zi = rho * rms * rng.standard_normal((shape[0], 1))
    return lfilter([rms * np.sqrt(1 - rho ** 2)], [1.0, -rho], xi, axis=1, zi=zi)[0]


def simulate_raster_pair(z_m, line_time_s, *, drift_rate_m_per_s, random_walk_m_per_sqrt_s, noise_rms_m,
                         noise_lag1=0.0, trace_fraction=0.5, shift_px=(0, 0), seed=0):
    """Two consecutive rasters of ``z_m`` with z drift and AR(1) noise (the model fitted above).

    Parameters
    ----------
    z_m : array_like, shape (rows, cols)
        The surface, metres.
    line_time_s : float
        Period of one raster line (trace and retrace), seconds; frame ``rows * line_time_s``.
    drift_rate_m_per_s, random_walk_m_per_sqrt_s, noise_rms_m, noise_lag1 : float
        The model's parameters (module docstring).
    trace_fraction : float
        Part of the line period during which the line's pixels are recorded.
    shift_px : (int, int)
        The second raster sees the surface rolled by this (as ``np.roll``).
    seed : int

    Returns
    -------
    raster_a, raster_b : ndarray

    Examples
    --------
    >>> a, b = simulate_raster_pair(np.zeros((8, 8)), 1.0, drift_rate_m_per_s=1e-9,
    ...                             random_walk_m_per_sqrt_s=0.0, noise_rms_m=0.0)
    >>> float(np.round((b - a).mean() * 1e9, 6))      # one 8 s frame later: 8 nm higher
    8.0
    """
    z = _check_image(z_m, "z_m")
    rng = np.random.default_rng(seed)
    rows, cols = z.shape
    tau = trace_fraction * line_time_s
    t_line = (np.arange(rows)[:, None] * line_time_s + (np.arange(cols)[None, :] + 0.5) / cols * tau)
    t = np.concatenate([t_line.ravel(), t_line.ravel() + rows * line_time_s])
    dt = np.diff(np.concatenate([[0.0], t]))
    walk = np.cumsum(rng.standard_normal(t.size) * np.sqrt(dt)) * random_walk_m_per_sqrt_s
    drift = (drift_rate_m_per_s * t + walk).reshape(2, rows, cols)
    b_surface = np.roll(z, tuple(int(v) for v in shift_px), (0, 1))
    return tuple(s + d + _ar1_noise(rng, z.shape, noise_rms_m, noise_lag1)
                 for s, d in ((z, drift[0]), (b_surface, drift[1])))


def _projected_lags(cov, n):
    """Lag-0 and lag-1 mean covariances of ``P cov P`` (P = I - U U^T: residual of a
    straight-line fit, U its orthonormal basis), in O(n^2) by expanding the rank-2 terms."""
    x = np.arange(n) - (n - 1) / 2
    U = np.column_stack([np.ones(n) / np.sqrt(n), x / np.linalg.norm(x)])
    CU = cov @ U
    G = U.T @ CU
    lag0 = np.trace(cov) - np.trace(G)
    UG = U @ G
    lag1 = (np.trace(cov, 1) - np.sum(U[:-1] * CU[1:]) - np.sum(CU[:-1] * U[1:]) + np.sum(UG[:-1] * U[1:]))
    return lag0 / n, lag1 / (n - 1)


def _fit_noise(resid, walk_var, tau_px_s):
    """(rms, rho) of AR(1) noise matching the residual's lag-0/lag-1 covariances."""
    n = resid.shape[1]
    m0 = float(np.mean(resid ** 2))
    m1 = float(np.mean(resid[:, 1:] * resid[:, :-1]))
    t = (np.arange(n) + 0.5) * tau_px_s
    w0, w1 = _projected_lags(np.minimum.outer(t, t) * walk_var, n)
    k = np.abs(np.subtract.outer(np.arange(n), np.arange(n)))
    target = (m1 / 2 - w1) / (m0 / 2 - w0)

    def gap(rho):
        q0, q1 = _projected_lags(rho ** k, n)
        return q1 / q0 - target
    rho = brentq(gap, -0.95, 0.995) if gap(-0.95) * gap(0.995) < 0 else (0.995 if gap(0.995) < 0 else -0.95)
    q0, _ = _projected_lags(rho ** k, n)
    return float(np.sqrt(max(m0 / 2 - w0, 0.0) / q0)), float(rho)


def fit_drift_and_noise(raster_a, raster_b, line_time_s, pixel_size_m, *, trace_fraction=0.5,
                        frame_interval_s=None, max_shift_px=20, crop_px=30, n_model=3, seed=0):
    """Fit z drift (rate, random walk) and z noise (rms, lag-1) from two consecutive rasters.

    Parameters
    ----------
    raster_a, raster_b : array_like, shape (rows, cols)
        Heights, metres, of the same area, ``raster_b`` taken after ``raster_a`` (trace lines
        as rows, as measured: not levelled).
    line_time_s : float
        Period of one raster line, seconds (1 Hz line rate: 1 s).
    pixel_size_m : float
        Pixel size, metres (reports the xy shift between the frames in metres).
    trace_fraction : float
        Part of the line period during which a line's pixels are recorded (trace only: 0.5).
    frame_interval_s : float, optional
        Time between the starts of the two rasters; default ``rows * line_time_s``.
    max_shift_px, crop_px : int
        For the alignment and the repeatability score (:func:`instrument_psnr_ssim`).
    n_model : int
        Seeds the fitted model is simulated with for ``model_psnr_db``.
    seed : int

    Returns
    -------
    DriftFit
        The fitted values; ``repeatability_psnr_db`` is the two rasters' PSNR by the
        instrument's protocol (both levelled, cropped, aligned) and ``model_psnr_db`` the mean
        of the same score on ``n_model`` pairs simulated with the fitted values on the mean of
        the two rasters (``residual_db``: how well the model reproduces the repeatability).

    Examples
    --------
    >>> from afmscan.sim.specimens import cs20ng_specimen        # doctest: +SKIP
    >>> a, b = simulate_raster_pair(cs20ng_specimen().z_m, 1.0, drift_rate_m_per_s=0.07e-9,
    ...     random_walk_m_per_sqrt_s=0.7e-9, noise_rms_m=0.6e-9, noise_lag1=0.5)  # doctest: +SKIP
    >>> fit_drift_and_noise(a, b, 1.0, 9.77e-9).noise_rms_m                   # doctest: +SKIP
    6.0e-10

    References
    ----------
    Issue 26 (items 2 and 4) and the calibration data's ``per_path_artefacts_measured.z_drift``.
    """
    a = _check_image(raster_a, "raster_a")
    b = _check_image(raster_b, "raster_b")
    if a.shape != b.shape:
        raise InputError(f"the two rasters must be the same shape, got {a.shape} and {b.shape}")
    if not (line_time_s > 0 and pixel_size_m > 0 and 0 < trace_fraction <= 1):
        raise InputError("line_time_s and pixel_size_m must be positive and trace_fraction in (0, 1]")
    rows, cols = a.shape
    interval = rows * line_time_s if frame_interval_s is None else float(frame_interval_s)
    shift, ca, cb = align_integer(a, b, max_shift_px)
    gap = interval + shift[0] * line_time_s
    diff = cb - ca
    x = np.arange(diff.shape[1]) - (diff.shape[1] - 1) / 2
    offs = diff.mean(axis=1)
    resid = diff - offs[:, None] - np.outer(diff @ x / (x @ x), x)
    rate = float(offs.mean() / gap)
    tau = trace_fraction * line_time_s
    # first pass without the noise's share of the line means, then with it
    walk_var = max(float(np.mean(np.diff(offs) ** 2)) / (2 * (line_time_s - tau / 3)), 0.0)
    rms, rho = _fit_noise(resid, walk_var, tau / cols)
    line_mean_var = rms ** 2 * (1 + rho) / (1 - rho) / diff.shape[1]
    walk_var = max((float(np.mean(np.diff(offs) ** 2)) - 4 * line_mean_var) / (2 * (line_time_s - tau / 3)), 0.0)
    rms, rho = _fit_noise(resid, walk_var, tau / cols)
    walk = float(np.sqrt(walk_var))
    score = {"crop_px": crop_px, "max_shift_px": max_shift_px}
    measured = instrument_psnr_ssim(level_reference_raster(a)[0], level_reference_raster(b)[0], **score)
    surface = (ca + cb) / 2
    model = [instrument_psnr_ssim(*(level_reference_raster(r)[0] for r in simulate_raster_pair(
        surface, line_time_s, drift_rate_m_per_s=rate, random_walk_m_per_sqrt_s=walk, noise_rms_m=rms,
        noise_lag1=rho, trace_fraction=trace_fraction, seed=[seed, k])), **score)["psnr_db"]
        for k in range(n_model)]
    return DriftFit(rate, float(walk * np.sqrt(2 / (3 * gap))), walk, rms, rho, tuple(shift),
                    (shift[0] * pixel_size_m, shift[1] * pixel_size_m), interval,
                    measured["psnr_db"], float(np.mean(model)))
