"""A seeded, continuous stream of drift and sensor noise for runs made of many blocks."""

from __future__ import annotations

import numpy as np

__all__ = ["DisturbanceStream"]


class DisturbanceStream:
    """Drift (input, V), sensor noise (V) and sensor faults for a truth plant, block by block.

    The drift is one continuous ramp plus random walk across blocks; ``peek(n)`` returns
    the next ``n`` samples without consuming them and ``advance(n)`` consumes them, so a
    block that stops early (a settling move) consumes only what it ran. ``peek_gain(n)``
    gives the sensor gain of the same samples (0 during a dropout); spikes are in the
    noise.

    Parameters
    ----------
    truth : TruthPlant
    seed : int
    disturb : bool
        False gives zeros (no drift, no noise).
    chunk : int
        Samples generated at a time.
    """

    def __init__(self, truth, seed=0, disturb=True, chunk=1 << 16):
        self._truth = truth
        self._rng = np.random.default_rng(seed)
        self._disturb = disturb
        self._chunk = int(chunk)
        m = truth.linear.n_inputs
        self._drift = np.zeros((0, m))
        self._noise = np.zeros((0, m))
        self._gain = np.ones((0, m))
        self._dropout_left = np.zeros(m, np.int64)
        self._pos = 0
        self._k0 = 0             # absolute index of the first buffered sample
        self._walk = np.zeros(m)
        self.samples_consumed = 0

    def _extend(self, need):
        m = self._drift.shape[1]
        n = max(self._chunk, need)
        if self._disturb:
            k = self._k0 + len(self._drift) + np.arange(n)
            ramp = self._truth.drift_input_V_per_s[None, :] * (k[:, None] * self._truth.Ts_s)
            steps = self._rng.standard_normal((n, m)) * self._truth.drift_input_rw_V
            walk = self._walk + np.cumsum(steps, axis=0)
            self._walk = walk[-1]
            drift = ramp + walk
            noise = self._rng.standard_normal((n, m)) * self._truth.noise_V_rms
            gain = self._faults(n, noise)
        else:
            drift = noise = np.zeros((n, m))
            gain = np.ones((n, m))
        self._drift = np.vstack([self._drift[self._pos:], drift])
        self._noise = np.vstack([self._noise[self._pos:], noise])
        self._gain = np.vstack([self._gain[self._pos:], gain])
        self._k0 += self._pos
        self._pos = 0

    def _faults(self, n, noise):
        """Sensor gain (0 in dropouts) for ``n`` new samples; adds spikes to ``noise``."""
        cfg = self._truth.config
        m = noise.shape[1]
        Ts = self._truth.Ts_s
        gain = np.ones((n, m))
        if cfg.spike_rate_per_s > 0:
            hit = self._rng.random((n, m)) < cfg.spike_rate_per_s * Ts
            sign = np.where(self._rng.random((n, m)) < 0.5, -1.0, 1.0)
            noise += hit * sign * (cfg.spike_m / self._truth.linear.sensor_m_per_V)
        if cfg.dropout_rate_per_s > 0:
            length = max(1, int(round(cfg.dropout_duration_s / Ts)))
            starts = self._rng.random((n, m)) < cfg.dropout_rate_per_s * Ts
            for a in range(m):
                left = int(self._dropout_left[a])
                for k in range(n):
                    if starts[k, a]:
                        left = max(left, length)
                    if left > 0:
                        gain[k, a] = 0.0
                        left -= 1
                self._dropout_left[a] = left
        return gain

    @property
    def chunk(self):
        """Samples generated at a time: blocks of at most this many draw the same numbers however they are cut."""
        return self._chunk

    def peek_gain(self, n):
        """Sensor gain of the next ``n`` samples (call after :meth:`peek` of at least n)."""
        if self._pos + n > len(self._gain):
            self._extend(n)
        return self._gain[self._pos:self._pos + n]

    def peek(self, n):
        """The next ``n`` samples of drift and noise, each (n, n_axes)."""
        if self._pos + n > len(self._drift):
            self._extend(n)
        return self._drift[self._pos:self._pos + n], self._noise[self._pos:self._pos + n]

    def advance(self, n):
        """Consume ``n`` samples."""
        self._pos += int(n)
        self.samples_consumed += int(n)
