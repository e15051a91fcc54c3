"""Swept-sine frequency-response measurement on a simulated stage axis.

The paper (Braker & Pao, Section II) measures its FRFs "using the method of swept
sines": at each frequency between 10 Hz and Nyquist the axis is excited with a sine,
after a settling period input and output are recorded, the first Fourier coefficient
of each is obtained by a numerical Fourier integral, and their ratio is the FRF at
that frequency. :func:`swept_sine_frf` does the same on a simulated axis: the truth
plant of :mod:`afmscan.stage.truth` (drift, sensor noise, creep, unmodelled modes and
the amplifier's limits) or any noise-free model.

Each frequency is moved onto the nearest value for which the measurement window holds
an exact integer number ``p`` of periods in an integer number ``M`` of samples
(``f = p / (M Ts)``); the rectangle-rule Fourier sum over the window is then exact for
a sinusoid and rejects a constant offset exactly. Each frequency is a separate
experiment that starts from rest, so the settling period only has to let the start-up
transient die out.

The linear response is computed by a vectorised modal simulation (one first-order
recursion per eigenvalue, :func:`scipy.signal.lfilter`), which is exact for a
diagonalisable system and orders of magnitude faster than stepping the state in
Python. The amplifier is not simulated but checked: the excitation amplitude is
capped so that neither the slew-rate limit (default 0.198 V per sample) nor the
saturation (+-10 V) is ever reached, which is verified on every sample, so the
amplifier is exactly linear during the sweep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from .axis import AxisModel
from .axis import _readonly as _ro
from .frf_io import MeasuredFRF
from .model import StageModel
from .npxy100a import DU_MAX_V, U_MAX_V
from .truth import TruthPlant
from scipy import signal

__all__ = ["SweptSineResult", "sweep_frequencies", "first_fourier_coefficient", "swept_sine_frf"]


@dataclass(frozen=True)
class SweptSineResult:
    """Outcome of a simulated swept-sine measurement.

    Attributes
    ----------
    frf : MeasuredFRF
        The measured frequency response (output sensor V per control V) at
        ``frf.freqs_Hz``, the frequencies actually used (see :func:`sweep_frequencies`).
    amplitude_V : ndarray
        Excitation amplitude at each frequency, control volts.
    window_samples, window_periods, settle_samples : ndarray of int
        Length of the Fourier window (samples and whole periods) and of the settling
        period before it, per frequency.
    max_du_V, max_u_V : float
        Largest sample-to-sample increment and largest magnitude of the excitation; both
        stay inside the amplifier's limits, so the amplifier is linear.
    duration_s : float
        Total time the sweep takes on the stage (settling included), seconds.
    seed : int or None
        Seed of the drift and noise (None for a noise-free measurement).
    """

    frf: MeasuredFRF
    amplitude_V: np.ndarray
    window_samples: np.ndarray
    window_periods: np.ndarray
    settle_samples: np.ndarray
    max_du_V: float
    max_u_V: float
    duration_s: float
    seed: int | None


def sweep_frequencies(Ts_s, f_min_Hz=10.0, f_max_Hz=None, n_points=200):
    """Log-spaced excitation frequencies from ``f_min_Hz`` to just below Nyquist.

    Parameters
    ----------
    Ts_s : float
        Sample period, seconds.
    f_min_Hz : float, optional
        Lowest frequency (the paper starts at 10 Hz).
    f_max_Hz : float, optional
        Highest frequency; default 0.98 times the Nyquist frequency ``1 / (2 Ts)``
        (a sine at Nyquist itself is not measurable: it is sampled at its zeros).
    n_points : int, optional
        Number of frequencies.

    Returns
    -------
    ndarray
        Frequencies in Hz, increasing.
    """
    if not Ts_s > 0:
        raise InputError("Ts_s must be positive")
    nyq = 0.5 / Ts_s
    f_max = 0.98 * nyq if f_max_Hz is None else float(f_max_Hz)
    if not 0 < f_min_Hz < f_max < nyq:
        raise InputError(f"need 0 < f_min_Hz < f_max_Hz < Nyquist ({nyq:g} Hz), "
                         f"got {f_min_Hz:g} and {f_max:g} Hz")
    if int(n_points) < 2:
        raise InputError("n_points must be at least 2")
    return np.geomspace(float(f_min_Hz), f_max, int(n_points))


def first_fourier_coefficient(x, freq_Hz, Ts_s):
    """First Fourier coefficient of ``x`` at ``freq_Hz`` over the whole of ``x``.

    ``X = (2 / M) sum_k x[k] exp(-j 2 pi f k Ts)`` over the ``M`` samples of ``x``, the
    rectangle rule for the Fourier integral ``(2 / T) int x(t) exp(-j w t) dt``. For
    ``x[k] = a sin(2 pi f k Ts + phi)`` it returns ``a exp(j (phi - pi/2))`` exactly when
    the window holds an integer number of periods (``f M Ts`` an integer).

    Parameters
    ----------
    x : array_like, shape (M,) or (M, n)
        Samples (columns are independent signals).
    freq_Hz : float
    Ts_s : float

    Returns
    -------
    complex or ndarray of complex
    """
    x = np.asarray(x, float)
    M = x.shape[0]
    k = np.arange(M)
    e = np.exp(-2j * np.pi * float(freq_Hz) * float(Ts_s) * k)
    return (2.0 / M) * (e @ x)


def _modal_form(A, B, C):
    """Eigenvalues and per-mode gains ``c_i b_i`` of a diagonalisable system."""
    lam, V = np.linalg.eig(np.asarray(A, float))
    if np.linalg.cond(V) > 1e10:
        raise InputError("the system is (nearly) defective: cannot simulate it in modal form")
    b = np.linalg.solve(V, np.asarray(B, float)[:, 0])
    c = np.asarray(C, float)[0] @ V
    keep = lam.imag >= 0
    weight = np.where(lam.imag > 0, 2.0, 1.0)   # a conjugate pair counts twice (real part)
    return lam[keep], (c * b * weight)[keep]


def _simulate_axis(axis: AxisModel, u):
    """Response of ``axis`` (delay included) from rest to input ``u`` (along axis 0)."""
    u = np.asarray(u, float)
    lam, g = _modal_form(axis.A, axis.B, axis.C)
    nd = axis.delay_samples
    n = u.shape[0]
    ud = np.zeros_like(u)
    if nd < n:
        ud[nd:] = u[:n - nd]
    ud = ud.astype(complex)
    y = np.zeros(u.shape)
    for lk, gk in zip(lam, g):
        # x[k+1] = lam x[k] + u[k], y[k] = x[k]: transfer function 1 / (z - lam)
        y += (gk * _lfilter([0.0, 1.0], [1.0, -lk], ud, axis=0)).real
    return y


def _resolve_plant(plant, axis):
    """(linear AxisModel, TruthPlant or None, column index, du_max, u_max) of ``plant``."""
    def pick(model):
        if axis is not None and not isinstance(axis, str) and not 0 <= int(axis) < model.n_inputs:
            raise InputError(f"axis index {axis} out of range; the plant has {model.n_inputs} axes")
        ax = model.axis(axis if axis is not None else 0)
        return ax, model.axis_names.index(ax.name)

    if isinstance(plant, TruthPlant):
        ax, k = pick(plant.linear)
        return ax, plant, k, plant.config.du_max_V, plant.config.u_max_V
    if isinstance(plant, StageModel):
        ax, k = pick(plant)
        return ax, None, k, plant.du_max_V, plant.u_max_V
    if isinstance(plant, AxisModel):
        return plant, None, 0, DU_MAX_V, U_MAX_V
    raise InputError("plant must be a TruthPlant, a StageModel or an AxisModel")


def swept_sine_frf(plant, freqs_Hz=None, *, axis=None, amplitude_V=1.0, settle_s=0.1,
                   window_s=0.1, min_periods=5, slew_margin=0.9, seed=0, disturb=True):
    """Measure an axis' frequency response by swept sines (paper Section II).

    At each frequency the axis, starting from rest, is driven by
    ``u[k] = a sin(2 pi f k Ts)``; after ``settle_s`` (at least three periods) the first
    Fourier coefficients of output and input are taken over a window of a whole
    number of periods (at least ``window_s`` and ``min_periods``), and their ratio is
    the FRF.

    Parameters
    ----------
    plant : TruthPlant, StageModel or AxisModel
        What is measured. A :class:`~afmscan.stage.truth.TruthPlant` adds its drift
        and sensor noise (unless ``disturb`` is False) and sets the amplifier limits;
        a model is measured noise-free, within its own limits (an AxisModel within
        those of the NPXY100A, 0.198 V per sample and +-10 V).
    freqs_Hz : array_like, optional
        Requested frequencies (Hz, below Nyquist); default
        ``sweep_frequencies(Ts)`` (200 points, 10 Hz to 0.98 Nyquist). Each is moved by
        less than ``1 / (2 M)`` relatively so the window holds whole periods.
    axis : str or int, optional
        Axis of a multi-axis plant (default the first).
    amplitude_V : float, optional
        Largest excitation amplitude, control volts. At high frequency it is lowered
        to ``slew_margin * du_max / (2 sin(pi f Ts))`` so the amplifier never slews.
    settle_s, window_s : float, optional
        Settling time and minimum Fourier-window length, seconds.
    min_periods : int, optional
        Minimum number of whole periods in the Fourier window.
    slew_margin : float, optional
        Fraction (0-1] of the slew-rate limit the excitation may use.
    seed : int, optional
        Seed of the drift and sensor noise.
    disturb : bool, optional
        If False, no drift and no noise even on a truth plant.

    Returns
    -------
    SweptSineResult

    Raises
    ------
    ValueError
        For bad arguments, or if the excitation would reach an amplifier limit.

    References
    ----------
    R. A. Braker and L. Y. Pao, "An application of the fast gradient method to model
    predictive control of an AFM x-y stage", Section II (swept sines, 10 Hz to Nyquist).
    """
    ax, truth, col, du_max, u_max = _resolve_plant(plant, axis)
    Ts = ax.Ts_s
    nyq = 0.5 / Ts
    f_req = sweep_frequencies(Ts) if freqs_Hz is None else np.atleast_1d(np.asarray(freqs_Hz, float))
    if f_req.ndim != 1 or f_req.size < 1 or not np.all(np.isfinite(f_req)):
        raise InputError("freqs_Hz must be a non-empty 1-D array of finite frequencies")
    if np.any(f_req <= 0) or np.any(f_req >= nyq):
        raise InputError(f"every frequency must lie strictly between 0 and Nyquist ({nyq:g} Hz)")
    if not (np.isfinite(amplitude_V) and 0 < amplitude_V <= u_max):
        raise InputError(f"amplitude_V must be in (0, {u_max:g}] V (the amplifier saturates at "
                         f"+-{u_max:g} V), got {amplitude_V!r}")
    if not 0 < slew_margin <= 1:
        raise InputError("slew_margin must be in (0, 1]")
    if not (settle_s >= 0 and window_s > 0) or int(min_periods) < 1:
        raise InputError("settle_s must be >= 0, window_s > 0 and min_periods >= 1")

    # whole periods p in whole samples M: f = p / (M Ts)
    p = np.maximum(int(min_periods), np.ceil(f_req * window_s - 1e-9)).astype(int)
    M = np.maximum(np.round(p / (f_req * Ts)).astype(int), 2 * p + 1)
    f = p / (M * Ts)
    if np.any(f >= nyq):
        raise InputError("a frequency is too close to Nyquist to be measured")
    S = np.maximum(np.ceil(settle_s / Ts), np.ceil(3.0 / (f * Ts))).astype(int)
    a = np.minimum(float(amplitude_V), slew_margin * du_max / (2.0 * np.sin(np.pi * f * Ts)))

    lengths = S + M
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    n_total = int(offsets[-1])
    if truth is not None and disturb:
        rng = np.random.default_rng(seed)
        drift, noise = truth.disturbances(n_total, rng)
        drift, noise = drift[:, col], noise[:, col]
        y_dist = _simulate_axis(ax, drift) + noise
    else:
        y_dist = None

    G = np.empty(f.size, complex)
    max_du = max_u = 0.0
    for i in range(f.size):
        k = np.arange(lengths[i])
        u = a[i] * np.sin(2 * np.pi * f[i] * Ts * k)
        max_du = max(max_du, float(np.max(np.abs(np.diff(np.r_[0.0, u])))))
        max_u = max(max_u, float(np.max(np.abs(u))))
        y = _simulate_axis(ax, u)
        if y_dist is not None:
            y = y + y_dist[offsets[i]:offsets[i + 1]]
        w = slice(S[i], S[i] + M[i])
        G[i] = first_fourier_coefficient(y[w], f[i], Ts) / first_fourier_coefficient(u[w], f[i], Ts)
    if max_du > du_max or max_u > u_max:
        raise InputError(f"the excitation reaches the amplifier limits (|du| {max_du:.4g} V, "
                         f"|u| {max_u:.4g} V); lower amplitude_V or slew_margin")
    frf = MeasuredFRF(_ro(f), _ro(G), Ts, "G_uz2stage")
    return SweptSineResult(frf, _ro(a), _ro(M), _ro(p), _ro(S), max_du, max_u, n_total * Ts,
                           seed if (truth is not None and disturb) else None)


def _lfilter(b, a, x, axis=-1):
    return signal.lfilter(b, a, x, axis=axis)
