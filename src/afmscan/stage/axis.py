"""One axis of a piezo stage: a SISO discrete model plus its input delay."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._shared.errors import InputError
from .realization import zpk_to_balanced_ss
from .._shared.cache import cache_key, quantize

__all__ = ["AxisModel", "delay_block", "axis_from_zpk", "axis_modes", "first_resonance_Hz", "dc_gain",
           "markov_parameters", "FINGERPRINT_SAMPLES"]

#: Samples of the impulse response in an axis' fingerprint (10 ms at 25 kHz: longer than the
#: slowest mode's time constant of the built-in stage, 6.6 ms).
FINGERPRINT_SAMPLES = 256


def _readonly(a):
    """A read-only copy of ``a`` (dtype kept), for the arrays of frozen dataclasses."""
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _frozen(a):
    return _readonly(np.asarray(a, dtype=float))


def delay_block(A_i, B_i, delay_samples):
    """State matrices of one axis with its input delay register (eq. 1 block).

    Returns
    -------
    A_blk : ndarray, shape (n_i + n_d, n_i + n_d)
        ``[[A_i, Psi_i], [0, S]]``.
    B_blk : ndarray, shape (n_i + n_d, 1)
        ``[0; e_{n_d}]``.
    """
    n = A_i.shape[0]
    nd = int(delay_samples)
    A = np.zeros((n + nd, n + nd))
    A[:n, :n] = A_i
    A[:n, n] = B_i[:, 0]
    A[n:, n:] = np.eye(nd, k=1)
    B = np.zeros((n + nd, 1))
    B[-1, 0] = 1.0
    return A, B


@dataclass(frozen=True)
class AxisModel:
    """SISO model of one stage axis, ``G(z) = z^{-delay} C (zI - A)^{-1} B``.

    The realisation ``(A, B, C)`` excludes the pure input delay of ``delay_samples``
    samples, which the MIMO model of the paper's eq. (1) adds as a shift register.

    Attributes
    ----------
    name : str
        Axis name, ``"x"`` or ``"y"``.
    A, B, C : ndarray
        Realisation of the delay-free part, shapes (n, n), (n, 1), (1, n).
        Input in control volts, output in sensor volts.
    delay_samples : int
        Input delay ``n_d`` in samples.
    Ts_s : float
        Sample period in seconds.
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    delay_samples: int
    Ts_s: float
    description: str = field(default="", compare=False)

    def __post_init__(self):
        A, B, C = _frozen(self.A), _frozen(self.B), _frozen(self.C)
        n = A.shape[0]
        if A.shape != (n, n) or B.shape != (n, 1) or C.shape != (1, n):
            raise InputError(f"axis {self.name!r}: inconsistent A, B, C shapes {A.shape}, {B.shape}, {C.shape}")
        if int(self.delay_samples) < 1:
            raise InputError("delay_samples must be at least 1 (the shift register of eq. 1)")
        if not self.Ts_s > 0:
            raise InputError("Ts_s must be positive")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "delay_samples", int(self.delay_samples))
        object.__setattr__(self, "Ts_s", float(self.Ts_s))

    @property
    def order(self) -> int:
        """Number of states of the delay-free part."""
        return self.A.shape[0]

    def fingerprint(self):
        """A portable key of the axis' dynamics: the same on every machine for the same model.

        Built by :func:`afmscan._shared.cache.cache_key` from the name, order, delay and sample
        period as given, and the first :data:`FINGERPRINT_SAMPLES` Markov parameters
        ``C A^k B`` with the DC gain, rounded to 1e-4 of their largest value
        (:func:`afmscan._shared.cache.quantize`). Markov parameters do not depend on the
        realisation's coordinates, and their last bits do not enter: a relative change of 1e-12
        in ``A, B, C`` moves them by ~3e-11 of the largest (measured on the NPXY100A), so two
        machines agree unless a value sits that close to a rounding boundary (a chance of ~1e-4
        for the key; a cache then recomputes).

        Examples
        --------
        >>> from afmscan.stage import npxy100a
        >>> x = npxy100a().axis("x")
        >>> x.fingerprint() == AxisModel("x", x.A * (1 + 1e-13), x.B, x.C, 10, 4e-5).fingerprint()
        True
        """
        h = markov_parameters(self.A, self.B, self.C, FINGERPRINT_SAMPLES)
        g = dc_gain(self.A, self.B, self.C).ravel()
        return cache_key("axis", self.name, self.order, self.delay_samples, repr(self.Ts_s),
                         quantize(h), quantize(g))[:24]

    def to_control(self, with_delay=True):
        """The axis as a python-control discrete state-space system (delay included by default)."""
        import control  # python-control: ~0.5 s of import (scipy.signal), only for a zpk model
        if with_delay:
            A, B = delay_block(self.A, self.B, self.delay_samples)
            C = np.hstack([self.C, np.zeros((1, self.delay_samples))])
        else:
            A, B, C = self.A, self.B, self.C
        return control.ss(A, B, C, 0, self.Ts_s)

    def frequency_response(self, freqs_Hz, with_delay=True):
        """Complex frequency response at ``freqs_Hz`` (sensor V per control V), via python-control."""
        import control  # python-control: ~0.5 s of import (scipy.signal), only for a zpk model
        f = np.atleast_1d(np.asarray(freqs_Hz, dtype=float))
        resp = control.frequency_response(self.to_control(with_delay), 2 * np.pi * f)
        return np.asarray(resp.complex).reshape(f.shape)

def axis_from_zpk(name, zeros, poles, gain, delay_samples, Ts_s, description=""):
    """Build an :class:`AxisModel` from a discrete zero-pole-gain description.

    Parameters
    ----------
    name : str
        Axis name.
    zeros, poles : array_like of complex
        Discrete zeros and poles of the delay-free, strictly proper part.
    gain : float
        Gain of the delay-free part.
    delay_samples : int
        Input delay in samples, added back as the shift register of eq. (1).
    Ts_s : float
        Sample period in seconds.

    Returns
    -------
    AxisModel
        With a balanced realisation (see :mod:`afmscan.stage.realization`).
    """
    A, B, C = zpk_to_balanced_ss(zeros, poles, gain)
    return AxisModel(name, A, B, C, delay_samples, Ts_s, description)


def axis_modes(A, Ts_s):
    """Natural frequencies (Hz) and damping ratios of a discrete system's poles.

    Returns
    -------
    list of (float, float)
        ``(frequency_Hz, zeta)`` for each real pole and each conjugate pair, sorted by
        frequency. Poles are mapped to the s-plane by ``s = ln(z) / Ts``.
    """
    p = np.linalg.eigvals(np.asarray(A, float))
    out = []
    for pk in p:
        if pk.imag < -1e-12 or abs(pk) == 0:
            continue
        s = np.log(pk) / Ts_s
        wn = abs(s)
        out.append((wn / (2 * np.pi), float(-s.real / wn) if wn > 0 else 1.0))
    return sorted(out)


def first_resonance_Hz(A, Ts_s, zeta_max=0.3):
    """Lowest natural frequency (Hz) among lightly damped (zeta < zeta_max) pole pairs."""
    for f, z in axis_modes(A, Ts_s):
        if z < zeta_max:
            return f
    return None


def markov_parameters(A, B, C, n):
    """The first ``n`` Markov parameters ``C A^k B`` (k = 0 .. n-1) of a SISO discrete system."""
    A = np.asarray(A, float)
    x = np.asarray(B, float)[:, 0].copy()
    c = np.asarray(C, float)[0]
    out = np.empty(int(n))
    for k in range(int(n)):
        out[k] = c @ x
        x = A @ x
    return out


def dc_gain(A, B, C):
    """DC gain ``C (I - A)^{-1} B`` of a discrete system."""
    n = np.asarray(A).shape[0]
    return np.asarray(C) @ np.linalg.solve(np.eye(n) - np.asarray(A), np.asarray(B))
