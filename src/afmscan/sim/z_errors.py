"""The height errors a real AFM adds to what the tip meets, beyond the z loop's lag and white noise.

Where each arises (Braker & Pao's μ-path instrument, the NPXY100A on an Agilent 5400; the values
of the shipped profile ``npxy100a-2019`` and where they come from are in
:mod:`afmscan.sim.instrument`):

``tip_radius_m``
    The tip is a paraboloid of this apex radius: the surface the z loop follows is the
    specimen dilated by it (:func:`afmscan.sim.specimens.tip_dilate`), which turns a hole's
    wall into a ramp of ``sqrt(2 R depth)``.
``z_noise_m_rms``, ``z_noise_correlation_s``
    Height noise as an Ornstein-Uhlenbeck process in time (rms and correlation time): the
    deflection noise coloured by the z loop. With a correlation time of 0 the noise is white
    and is the timing's ``height_noise_m_rms`` (today's model).
``z_drift_m_per_s``, ``z_drift_random_walk_m_per_sqrt_s``
    The sample frame's z drift (thermal, the z piezo's creep) over the whole run: a linear
    rate plus a random walk of that intensity, the same clock for every state.
``path_slope`` (mean, sd), dimensionless
    A μ-path's own tilt along its length (creep of the z piezo after an engagement, the
    sample's tilt not removed by levelling): one slope per path, drawn from a normal law.
``engage_transient_m``, ``engage_transient_length_m``
    After the tip engages, the first pixels of a path read low (or high) by this much,
    decaying exponentially along the path with this e-folding length.
``path_xy_jitter_m_rms``
    Per path, the tip is where the sensor says plus an offset of this rms per axis (sensor
    drift between engagements, thermal drift of the tip over the sample).
``xy_drift_m_per_s``, ``xy_drift_random_walk_m_per_sqrt_s``
    The tip's lateral drift over the sample, which the stage's sensor does not see (thermal
    drift of the microscope's frame): per axis a linear rate plus a random walk of that
    intensity, over the whole run. A raster of 512 s is distorted by it and two rasters
    differ by it; a 34 s μ-path scan sees it as a few nm of offset from path to path.

Every source is zero in :data:`IDEAL`, and a zero source draws no random numbers, so the
ideal model reproduces the earlier simulation bit for bit. Each source has a random stream of
its own (``numpy.random.default_rng([seed, k])``), so switching one on leaves the others' draws
unchanged (the ablation compares like with like).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from .._shared.kernels import kernel_module

__all__ = ["ZErrors", "IDEAL", "ZErrorStreams"]


@dataclass(frozen=True)
class ZErrors:
    """The height-error sources of an instrument (SI units; see the module docstring)."""

    tip_radius_m: float = 0.0
    z_noise_m_rms: float = 0.0
    z_noise_correlation_s: float = 0.0
    z_drift_m_per_s: float = 0.0
    z_drift_random_walk_m_per_sqrt_s: float = 0.0
    path_slope_mean: float = 0.0
    path_slope_sd: float = 0.0
    engage_transient_m: float = 0.0
    engage_transient_length_m: float = 0.0
    path_xy_jitter_m_rms: float = 0.0
    xy_drift_m_per_s: float = 0.0
    xy_drift_random_walk_m_per_sqrt_s: float = 0.0

    def __post_init__(self):
        for k, v in self.__dict__.items():
            if not np.isfinite(v):
                raise InputError(f"{k} must be a finite number, got {v!r}")
        for k in ("tip_radius_m", "z_noise_m_rms", "z_noise_correlation_s", "z_drift_random_walk_m_per_sqrt_s",
                  "path_slope_sd", "engage_transient_length_m", "path_xy_jitter_m_rms",
                  "xy_drift_random_walk_m_per_sqrt_s"):
            if getattr(self, k) < 0:
                raise InputError(f"{k} must not be negative, got {getattr(self, k)!r}")
        if self.engage_transient_m and not self.engage_transient_length_m > 0:
            raise InputError("engage_transient_length_m must be positive when engage_transient_m is set")

    @property
    def coloured_noise(self):
        """True if the noise is the OU process (else the timing's white ``height_noise_m_rms``)."""
        return self.z_noise_correlation_s > 0 and self.z_noise_m_rms > 0

    @property
    def lateral_drift(self):
        """True if the tip drifts laterally over the sample."""
        return bool(self.xy_drift_m_per_s or self.xy_drift_random_walk_m_per_sqrt_s)

    @property
    def per_path(self):
        """True if any per-path source is on."""
        return bool(self.path_slope_mean or self.path_slope_sd or self.engage_transient_m or self.path_xy_jitter_m_rms)

    def only(self, *names):
        """These sources alone (the others zero), for an ablation."""
        return ZErrors(**{k: v for k, v in self.__dict__.items() if any(k.startswith(n) for n in names)})


IDEAL = ZErrors()


#: The random walks (z and lateral drift) are drawn on knots this far apart and interpolated
#: linearly between them: what a walk of 1 nm/sqrt(s) does within 1 ms is 0.03 nm, below any other
#: error source, and one draw per knot instead of per 40 us sample is 25x fewer draws.
WALK_STEP_S = 1e-3


class _Walk:
    """A random walk of intensity ``sigma`` per sqrt(second) in ``dim`` dimensions, 0 at the first
    time asked for, evaluated at non-decreasing times (knots every :data:`WALK_STEP_S`)."""

    def __init__(self, sigma, dim, rng):
        self.sigma, self.dim, self.rng = float(sigma), int(dim), rng
        self.t0 = None
        self.k0 = 0                        # index of the first knot kept
        self.w = np.zeros((1, self.dim))   # the kept knots' values
        self.t_last = -np.inf

    def at(self, t):
        t = np.asarray(t, float)
        if self.t0 is None:
            self.t0 = float(t[0])
        if t[0] < self.t_last - 1e-12 or np.any(np.diff(t) < -1e-12):
            raise ValueError("drift times must not decrease")
        self.t_last = float(t[-1])
        u = (t - self.t0) / WALK_STEP_S
        need = int(np.floor(u[-1])) + 2 - self.k0         # knots up to one past the last time
        if need > len(self.w):
            steps = self.rng.standard_normal((need - len(self.w), self.dim)) * (self.sigma * np.sqrt(WALK_STEP_S))
            self.w = np.vstack([self.w, self.w[-1] + np.cumsum(steps, axis=0)])
        knots = np.arange(self.k0, self.k0 + len(self.w), dtype=float)
        out = np.empty((t.size, self.dim))
        for d in range(self.dim):
            out[:, d] = np.interp(u, knots, self.w[:, d])
        keep = max(0, int(np.floor(u[-1])) - self.k0)      # later calls start at or after this knot
        self.w, self.k0 = self.w[keep:], self.k0 + keep
        return out


class ZErrorStreams:
    """The random state of one run's height errors: drift and noise continue across calls.

    Parameters
    ----------
    errors : ZErrors
    Ts_s : float
        The sample period (noise and drift are sampled on it).
    seed : int or sequence
        The run's seed; each source takes its own stream from it.
    """

    def __init__(self, errors, Ts_s, seed):
        self.e = errors
        self.Ts = float(Ts_s)
        base = list(np.atleast_1d(seed).astype(np.int64))
        self._rng_noise = np.random.default_rng(base + [101])
        self._walk_z = _Walk(errors.z_drift_random_walk_m_per_sqrt_s, 1, np.random.default_rng(base + [102]))
        self._rng_path = np.random.default_rng(base + [103])
        self._walk_xy = _Walk(errors.xy_drift_random_walk_m_per_sqrt_s, 2, np.random.default_rng(base + [104]))
        self._noise_prev = None

    def noise(self, n):
        """``n`` consecutive samples of the OU noise (continuing the previous call's)."""
        e = self.e
        if not e.coloured_noise or n == 0:
            return np.zeros(n)
        phi = float(np.exp(-self.Ts / e.z_noise_correlation_s))
        if self._noise_prev is None:       # the process starts in its stationary law
            self._noise_prev = float(self._rng_noise.standard_normal() * e.z_noise_m_rms)
        prev = self._noise_prev
        w = self._rng_noise.standard_normal(n) * (e.z_noise_m_rms * np.sqrt(1.0 - phi * phi))
        # y(k) = phi y(k-1) + w(k) is the z loop's first-order lag with a = 1 - phi on w / a
        # (the same kernel as afmscan.sim.z_feedback: no scipy.signal import)
        a = 1.0 - phi
        lag = kernel_module(__package__, "zloop", "numba").first_order_lag
        out = lag(np.ascontiguousarray(w / a), a, float(prev))
        self._noise_prev = float(out[-1])
        return out

    def drift(self, t_s):
        """The z drift at the (non-decreasing) times ``t_s`` (continuing the previous call's walk)."""
        e = self.e
        t = np.asarray(t_s, float)
        out = e.z_drift_m_per_s * t
        if e.z_drift_random_walk_m_per_sqrt_s and t.size:
            out = out + self._walk_z.at(t)[:, 0]
        return out

    def xy_drift(self, t_s):
        """The tip's lateral offset over the sample (n, 2: x, y metres) at non-decreasing times ``t_s``."""
        e = self.e
        t = np.asarray(t_s, float)
        out = np.repeat((e.xy_drift_m_per_s * t)[:, None], 2, axis=1)
        if e.xy_drift_random_walk_m_per_sqrt_s and t.size:
            out = out + self._walk_xy.at(t)
        return out

    def path(self):
        """One path's draws: ``(slope, jitter_xy_m)``."""
        e = self.e
        slope = e.path_slope_mean + (self._rng_path.standard_normal() * e.path_slope_sd if e.path_slope_sd else 0.0)
        jit = (self._rng_path.standard_normal(2) * e.path_xy_jitter_m_rms if e.path_xy_jitter_m_rms
               else np.zeros(2))
        return float(slope), jit

    def path_profile(self, along_m, slope):
        """Height error along a path at distances ``along_m`` from its start: tilt and engage transient."""
        e = self.e
        out = slope * np.asarray(along_m, float)
        if e.engage_transient_m:
            out = out + e.engage_transient_m * np.exp(-np.asarray(along_m, float) / e.engage_transient_length_m)
        return out
