"""System identification of a stage axis: FRF -> impulse response -> ERA -> model.

The pipeline of the paper's Section II (Braker & Pao):

1. measure the FRF by swept sines (:func:`afmscan.stage.swept_sine.swept_sine_frf` on a
   simulated stage, or read a measured file with :func:`afmscan.stage.frf_io.load_frf`);
2. remove the known input delay of ``n_d`` samples (:func:`remove_delay`);
3. obtain the impulse response (Markov parameters) by an inverse FFT of the FRF,
   interpolated onto a uniform frequency grid up to Nyquist (:func:`impulse_from_frf`);
4. realise it with the eigensystem realisation algorithm (ERA, Juang & Pappa 1985):
   Hankel matrix, singular values, truncation to the chosen order (:func:`era`,
   :func:`suggest_order`);
5. optionally refine the realised model against the FRF by least squares on its modal
   parameters (:func:`refine_modal_fit`): poles by Gauss-Newton, residues (B and C with
   A fixed) by linear least squares at every step (variable projection), relative
   error on the measured (log-spaced) frequencies;
6. realise the result in balanced coordinates (good conditioning for the MPC, see
   :mod:`afmscan.stage.realization`) and add the delay back as the shift register of
   eq. (1) (:class:`~afmscan.stage.axis.AxisModel`).

:func:`identify_axis` runs steps 2-6; :func:`identify_simulated` runs the whole chain
on the truth plant of a model.

References
----------
R. A. Braker and L. Y. Pao, "An application of the fast gradient method to model
predictive control of an AFM x-y stage", Section II and eq. (1).

J.-N. Juang and R. S. Pappa, "An eigensystem realization algorithm for modal parameter
identification and model reduction", J. Guidance, Control, and Dynamics 8(5):620-627,
1985.

G. H. Golub and V. Pereyra, "The differentiation of pseudo-inverses and nonlinear least
squares problems whose variables separate", SIAM J. Numer. Anal. 10(2):413-432, 1973
(variable projection).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize

from .._shared.errors import InputError
from .axis import AxisModel, axis_modes, dc_gain
from .axis import _readonly as _ro
from .frf_io import MeasuredFRF, relative_error_stats
from .model import StageModel, assemble_stage
from .realization import balanced_realization
from .swept_sine import SweptSineResult, swept_sine_frf, sweep_frequencies
from .npxy100a import npxy100a
from .truth import truth_plant

__all__ = [
    "EraResult", "Identification", "remove_delay", "impulse_from_frf", "era", "suggest_order",
    "stabilize", "refine_modal_fit", "identify_axis", "identify_simulated", "compare_resonances",
    "with_axis",
    "SweptSineResult", "swept_sine_frf", "sweep_frequencies",
]

DEFAULT_BAND_HZ = (10.0, 5000.0)


# --------------------------------------------------------------------------- results

@dataclass(frozen=True)
class EraResult:
    """A realisation by the eigensystem realisation algorithm.

    Attributes
    ----------
    A, B, C : ndarray
        Realisation of order ``n``: shapes (n, n), (n, 1), (1, n); ``D`` is zero.
    singular_values : ndarray
        All singular values of the Hankel matrix ``H(0)``, largest first.
    n_rows, n_cols : int
        Size of the Hankel matrix (block rows and columns).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    singular_values: np.ndarray
    n_rows: int
    n_cols: int

    @property
    def order(self):
        return self.A.shape[0]


@dataclass(frozen=True)
class Identification:
    """An identified stage axis and how well it fits the FRF it came from.

    Attributes
    ----------
    axis : AxisModel
        The identified axis: balanced, stable, strictly proper delay-free part plus the
        input delay (shift register of eq. 1).
    frf : MeasuredFRF
        The FRF it was identified from (delay included).
    era : EraResult
        The ERA realisation before refinement (delay-free).
    era_axis : AxisModel
        The stabilised ERA model as an axis (for comparison with the refined one).
    error : dict
        :func:`~afmscan.stage.frf_io.relative_error_stats` of ``axis`` against ``frf``
        over ``band_Hz``.
    era_error : dict
        The same for ``era_axis``.
    refined : bool
        Whether the least-squares refinement was applied.
    band_Hz : tuple of float
        Band of the fit and of the error statistics, Hz.
    n_impulse : int
        Length of the impulse response given to the ERA, samples.
    """

    axis: AxisModel
    frf: MeasuredFRF
    era: EraResult
    era_axis: AxisModel
    error: dict
    era_error: dict
    refined: bool
    band_Hz: tuple
    n_impulse: int

    def modes(self):
        """Natural frequency (Hz) and damping ratio of each pole (pair), by frequency."""
        return [{"frequency_Hz": float(f), "damping": float(z)}
                for f, z in axis_modes(self.axis.A, self.axis.Ts_s)]

    def dc_gain(self):
        """DC gain of the identified axis, sensor V per control V."""
        return float(dc_gain(self.axis.A, self.axis.B, self.axis.C)[0, 0])

    def stage_model(self, du_max_V=0.198, u_max_V=10.0, sensor_m_per_V=5e-6) -> StageModel:
        """The identified axis as a one-axis :class:`~afmscan.stage.model.StageModel`.

        Write it with :func:`~afmscan.stage.model.save_model`; combine axes identified
        separately with :func:`~afmscan.stage.model.assemble_stage`.
        """
        return assemble_stage([self.axis], du_max_V, u_max_V, sensor_m_per_V)

    def summary(self, n_singular_values=30):
        """A JSON-ready summary (what ``afmscan identify --json`` prints)."""
        p = np.linalg.eigvals(self.axis.A)
        sv = self.era.singular_values
        return {
            "axis": self.axis.name,
            "order": self.axis.order,
            "delay_samples": self.axis.delay_samples,
            "Ts_s": self.axis.Ts_s,
            "band_Hz": [float(b) for b in self.band_Hz],
            "median_rel_error": self.error["median_rel_error"],
            "max_rel_error": self.error["max_rel_error"],
            "n_points": self.error["n_points"],
            "era_median_rel_error": self.era_error["median_rel_error"],
            "era_max_rel_error": self.era_error["max_rel_error"],
            "refined": self.refined,
            "dc_gain": self.dc_gain(),
            "modes": self.modes(),
            "max_pole_magnitude": float(np.max(np.abs(p))),
            "stable": bool(np.max(np.abs(p)) < 1.0),
            "strictly_proper": True,
            "singular_values": [float(s) for s in sv[:n_singular_values]],
            "suggested_order": suggest_order(sv),
            "hankel_size": [self.era.n_rows, self.era.n_cols],
            "n_impulse": self.n_impulse,
        }


# --------------------------------------------------------------------------- steps

def _check_frf(freqs_Hz, response, Ts_s):
    f = np.asarray(freqs_Hz, float)
    G = np.asarray(response, complex)
    if f.ndim != 1 or f.shape != G.shape or f.size < 4:
        raise InputError("the FRF needs matching 1-D frequency and response arrays of at least 4 points")
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(G))):
        raise InputError("the FRF contains NaN or infinite values")
    if not (Ts_s is not None and np.isfinite(Ts_s) and Ts_s > 0):
        raise InputError("a positive sample period Ts_s is needed (the FRF file does not give one)")
    if np.any(np.diff(f) <= 0) or f[0] <= 0:
        raise InputError("FRF frequencies must be positive and strictly increasing")
    if f[-1] > 0.5 / Ts_s * (1 + 1e-9):
        raise InputError(f"FRF frequencies go above Nyquist ({0.5 / Ts_s:g} Hz for Ts = {Ts_s:g} s)")
    if np.any(G == 0):
        raise InputError("the FRF has exact zeros; relative errors are undefined there")
    return f, G


def remove_delay(freqs_Hz, response, delay_samples, Ts_s):
    """Remove a known input delay from an FRF: ``G(f) exp(+j 2 pi f n_d Ts)``.

    Parameters
    ----------
    freqs_Hz : array_like
    response : array_like of complex
    delay_samples : int
        The known delay ``n_d`` (the paper's n_d = 10 at 25 kHz).
    Ts_s : float
        Sample period, seconds.

    Returns
    -------
    ndarray of complex
        The FRF of the delay-free part.

    References
    ----------
    Braker & Pao, Section II ("this amount of delay is first removed").
    """
    if int(delay_samples) != delay_samples or delay_samples < 0:
        raise InputError(f"delay_samples must be a non-negative integer, got {delay_samples!r}")
    f = np.asarray(freqs_Hz, float)
    return np.asarray(response, complex) * np.exp(2j * np.pi * f * Ts_s * int(delay_samples))


def impulse_from_frf(freqs_Hz, response, Ts_s, n_samples=8192):
    """Impulse response (Markov parameters) of a discrete system from its FRF.

    The FRF is interpolated onto the uniform grid ``k / (N Ts)``, ``k = 0 .. N/2``
    (DC to Nyquist), in log-magnitude and unwrapped phase; below the lowest measured
    frequency the magnitude is held and the phase goes linearly to the nearest
    multiple of pi at DC (0 for a positive DC gain), above the highest both are held. The inverse real FFT then gives ``h[0..N-1]`` with
    ``H(e^{j w Ts}) = sum_k h[k] e^{-j w k Ts}`` (``h[0]`` is the feed-through, ``h[k]``
    the ``k``-th Markov parameter ``C A^{k-1} B``).

    Parameters
    ----------
    freqs_Hz : array_like
        Increasing frequencies, Hz, up to Nyquist.
    response : array_like of complex
        FRF at ``freqs_Hz`` (delay removed first, see :func:`remove_delay`).
    Ts_s : float
        Sample period, seconds.
    n_samples : int, optional
        ``N``, even. It must exceed the time the slowest mode takes to decay, or the
        impulse response aliases in time (8192 samples = 0.33 s at 25 kHz).

    Returns
    -------
    ndarray, shape (n_samples,)

    References
    ----------
    Braker & Pao, Section II ("the impulse responses required by the ERA are obtained
    via an inverse Fourier transform on the FRF data").
    """
    f, G = _check_frf(freqs_Hz, response, Ts_s)
    N = int(n_samples)
    if N < 16 or N % 2:
        raise InputError(f"n_samples must be an even integer >= 16, got {n_samples!r}")
    fg = np.arange(N // 2 + 1) / (N * Ts_s)
    logmag = np.interp(fg, f, np.log(np.abs(G)))
    phase = np.unwrap(np.angle(G))
    # a real system's phase at DC is a multiple of pi (0 for a positive DC gain): go
    # linearly to the multiple nearest to the phase at the lowest frequency
    phase_dc = np.pi * np.round(phase[0] / np.pi)
    ph = np.interp(fg, np.r_[0.0, f], np.r_[phase_dc, phase])
    Hg = np.exp(logmag + 1j * ph)
    Hg[0] = Hg[0].real
    Hg[-1] = Hg[-1].real
    return np.fft.irfft(Hg, n=N)


def era(markov, order, n_rows=None, n_cols=None):
    """Eigensystem realisation algorithm (Juang & Pappa 1985), SISO.

    With the Hankel matrices ``H(0)[i, j] = h[1 + i + j]`` and
    ``H(1)[i, j] = h[2 + i + j]`` and the truncated singular value decomposition
    ``H(0) ~ U_n S_n V_n^T``, the realisation is ``A = S_n^{-1/2} U_n^T H(1) V_n S_n^{-1/2}``,
    ``B`` the first column of ``S_n^{1/2} V_n^T`` and ``C`` the first row of
    ``U_n S_n^{1/2}``.

    Parameters
    ----------
    markov : array_like
        ``h[0], h[1], ...``: the impulse response; ``h[0]`` (feed-through) is ignored,
        so the realisation is strictly proper.
    order : int
        Model order ``n`` (the number of singular values kept).
    n_rows, n_cols : int, optional
        Hankel size; default ``min(500, (len(markov) - 2) // 2)`` each.

    Returns
    -------
    EraResult

    References
    ----------
    J.-N. Juang and R. S. Pappa, J. Guidance, Control, and Dynamics 8(5):620-627, 1985.
    """
    h = np.asarray(markov, float).ravel()
    if not np.all(np.isfinite(h)):
        raise InputError("the impulse response contains NaN or infinite values")
    avail = h.size - 2
    r = int(n_rows) if n_rows is not None else min(500, avail // 2)
    c = int(n_cols) if n_cols is not None else min(500, avail // 2)
    if r < 1 or c < 1 or r + c - 1 > avail:
        raise InputError(f"a {r}x{c} Hankel matrix needs at least {r + c + 1} impulse samples, "
                         f"got {h.size}")
    n = int(order)
    if n < 1 or n > min(r, c):
        raise InputError(f"order must be between 1 and {min(r, c)} (the Hankel size), got {order!r}")
    idx = np.arange(r)[:, None] + np.arange(c)[None, :]
    H0 = h[1 + idx]
    H1 = h[2 + idx]
    U, s, Vt = linalg.svd(H0, full_matrices=False)
    if s[n - 1] <= s[0] * 1e-14:
        raise InputError(f"the Hankel matrix has rank below {n}: choose a lower order")
    sq = np.sqrt(s[:n])
    Un, Vn = U[:, :n], Vt[:n].T
    A = (Un.T @ H1 @ Vn) / sq[:, None] / sq[None, :]
    B = (sq[:, None] * Vn.T)[:, :1]
    C = (Un * sq[None, :])[:1, :]
    return EraResult(_ro(A), _ro(B), _ro(C), _ro(s), r, c)


def suggest_order(singular_values, rel_tol=0.02, max_order=40):
    """A model order from the Hankel singular values.

    The smallest ``n`` for which ``sigma_{n+1} / sigma_1 < rel_tol``, capped at
    ``max_order``. Noise-free data show a sharp drop at the true order; measured data
    decay gradually, and this keeps the states whose singular values stand above the
    ``rel_tol`` level (12 for the real NPXY100A x axis with the default). Look at the
    singular values before trusting it.

    Parameters
    ----------
    singular_values : array_like
        Largest first (``EraResult.singular_values``).
    rel_tol : float, optional
    max_order : int, optional

    Returns
    -------
    int
    """
    s = np.asarray(singular_values, float)
    if s.ndim != 1 or s.size < 2 or not s[0] > 0:
        raise InputError("need at least two singular values, the first positive")
    if not 0 < rel_tol < 1:
        raise InputError("rel_tol must be in (0, 1)")
    below = np.nonzero(s[1:] / s[0] < rel_tol)[0]
    n = int(below[0]) + 1 if below.size else s.size
    return int(min(n, max_order, s.size))


# ----------------------------------------------------------------- modal parameters

def _split_poles(lam, tol=1e-9):
    lam = np.asarray(lam, complex)
    real = np.array([p.real for p in lam if abs(p.imag) <= tol])
    cplx = np.array([p for p in lam if p.imag > tol])
    return real, cplx


def stabilize(poles, r_max=0.9999):
    """Reflect poles outside the unit circle inside it (``p -> p / |p|^2``), cap at ``r_max``.

    Parameters
    ----------
    poles : array_like of complex
    r_max : float, optional
        Largest allowed pole magnitude.

    Returns
    -------
    ndarray of complex
        Same order as the input.
    """
    p = np.asarray(poles, complex).copy()
    r = np.abs(p)
    out = r > 1
    p[out] = p[out] / r[out] ** 2
    r = np.abs(p)
    big = r > r_max
    p[big] = p[big] / r[big] * r_max
    return p


def _logit(x):
    return np.log(x) - np.log1p(-x)


def _sigmoid(a):
    return 1.0 / (1.0 + np.exp(-a))


def _pack(real, cplx):
    """Unconstrained parameters for poles: real p = tanh(c); pair r = sig(a), angle = pi sig(b)."""
    eps = 1e-7
    c = np.arctanh(np.clip(real, -1 + eps, 1 - eps))
    r = np.clip(np.abs(cplx), eps, 1 - eps)
    th = np.clip(np.angle(cplx), eps, np.pi - eps)
    return np.concatenate([c, _logit(r), _logit(th / np.pi)])


def _unpack(x, n_real, n_cplx):
    real = np.tanh(x[:n_real])
    r = _sigmoid(x[n_real:n_real + n_cplx])
    th = np.pi * _sigmoid(x[n_real + n_cplx:])
    return real, r * np.exp(1j * th)


def _basis(real, cplx, z, delay):
    """Columns: 1/(z-p) per real pole; (1/(z-p) + 1/(z-p*)), j(1/(z-p) - 1/(z-p*)) per pair."""
    cols = [1.0 / (z - p) for p in real]
    for p in cplx:
        a, b = 1.0 / (z - p), 1.0 / (z - np.conj(p))
        cols += [a + b, 1j * (a - b)]
    P = np.array(cols).T.reshape(z.size, -1)
    return P * (z ** (-delay))[:, None]


def _residues(real, cplx, z, delay, G, w):
    P = _basis(real, cplx, z, delay) * w[:, None]
    y = G * w
    M = np.vstack([P.real, P.imag])
    yy = np.concatenate([y.real, y.imag])
    theta = linalg.lstsq(M, yy, lapack_driver="gelsd")[0]
    return theta, yy - M @ theta


def _modal_ss(real, cplx, theta):
    """Real modal (A, B, C) of sum theta_k basis_k (see :func:`_basis`)."""
    n = len(real) + 2 * len(cplx)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    C = np.zeros((1, n))
    i = 0
    for p in real:
        A[i, i] = p
        B[i, 0] = 1.0
        C[0, i] = theta[i]
        i += 1
    j = len(real)
    for p in cplx:
        rho = theta[j] + 1j * theta[j + 1]     # rho/(z-p) + conj(rho)/(z-conj(p))
        a, b = p.real, p.imag
        A[i:i + 2, i:i + 2] = [[a, b], [-b, a]]
        B[i:i + 2, 0] = [0.0, 1.0]
        c1 = 2.0 * rho.real
        c0 = (-2.0 * (rho * np.conj(p)).real + c1 * a) / b
        C[0, i:i + 2] = [c0, c1]
        i += 2
        j += 2
    return A, B, C


def _fit_weights(f, G, band_Hz, out_of_band_weight):
    inband = (f >= band_Hz[0]) & (f <= band_Hz[1])
    return np.where(inband, 1.0, float(out_of_band_weight)) / np.abs(G)


def refine_modal_fit(A, B, C, freqs_Hz, response, Ts_s, delay_samples, band_Hz=DEFAULT_BAND_HZ,
                     out_of_band_weight=0.1, loss="cauchy", f_scale=0.05, max_nfev=2000):
    """Least-squares refinement of a realised model against a measured FRF.

    Minimises ``sum_i w_i^2 |G_i - z_i^{-n_d} C (z_i I - A)^{-1} B|^2`` with
    ``w_i = 1 / |G_i|`` inside ``band_Hz`` and ``out_of_band_weight / |G_i|`` outside
    (relative error on the measured, log-spaced, frequencies). The model is written
    in modal form, ``sum_k r_k / (z - p_k)``: the poles are parametrised so that they
    always lie inside the unit circle (real ``p = tanh c``; pairs by radius
    ``sigmoid(a)`` and angle ``pi sigmoid(b)``) and moved by
    :func:`scipy.optimize.least_squares`; for each set of poles the residues (B and C
    with A fixed) are the linear least-squares solution (variable projection), so the
    two stages "B/C with A fixed, then all" are solved together. A first pass uses
    plain least squares; a second pass, started from it, uses the robust ``loss``
    so that a few points of large relative error (anti-resonance notches, noisy
    high-frequency points) do not dominate the fit.

    Parameters
    ----------
    A, B, C : array_like
        Starting realisation (e.g. from :func:`era`), delay-free, diagonalisable with
        no repeated poles.
    freqs_Hz, response : array_like
        The FRF, delay included.
    Ts_s : float
        Sample period, seconds.
    delay_samples : int
        Known input delay ``n_d``.
    band_Hz : (float, float), optional
        Band of full weight.
    out_of_band_weight : float, optional
        Relative weight of points outside the band (keeps the model sensible there).
    loss : {"cauchy", "soft_l1", "huber", "arctan", "linear"}, optional
        Loss of the second pass (:func:`scipy.optimize.least_squares`); "linear"
        skips it.
    f_scale : float, optional
        Relative error at which the robust loss starts to discount a point.
    max_nfev : int, optional
        Limit on model evaluations per pass.

    Returns
    -------
    A, B, C : ndarray
        Real modal realisation of the refined model (strictly proper, stable). Balance
        it with :func:`~afmscan.stage.realization.balanced_realization`.

    References
    ----------
    Golub & Pereyra 1973 (variable projection).
    """
    f, G = _check_frf(freqs_Hz, response, Ts_s)
    nd = int(delay_samples)
    lam = stabilize(np.linalg.eigvals(np.asarray(A, float)))
    real, cplx = _split_poles(lam)
    if len(real) + 2 * len(cplx) != np.asarray(A).shape[0]:
        raise InputError("could not pair the poles of A into real poles and conjugate pairs")
    z = np.exp(2j * np.pi * f * Ts_s)
    w = _fit_weights(f, G, band_Hz, out_of_band_weight)
    nr, nc = len(real), len(cplx)

    def resid(x):
        return _residues(*_unpack(x, nr, nc), z, nd, G, w)[1]

    if loss not in ("cauchy", "soft_l1", "huber", "arctan", "linear"):
        raise InputError(f"unknown loss {loss!r}")
    if not f_scale > 0:
        raise InputError("f_scale must be positive")
    x0 = _pack(real, cplx)
    sol = optimize.least_squares(resid, x0, method="trf", x_scale="jac", max_nfev=int(max_nfev))
    x = sol.x if np.sum(sol.fun ** 2) <= np.sum(resid(x0) ** 2) else x0
    if loss != "linear":
        sol = optimize.least_squares(resid, x, method="trf", x_scale="jac", loss=loss,
                                     f_scale=float(f_scale), max_nfev=int(max_nfev))
        x = sol.x
    real, cplx = _unpack(x, nr, nc)
    theta, _ = _residues(real, cplx, z, nd, G, w)
    return _modal_ss(real, cplx, theta)


def _balanced_axis(name, A, B, C, delay, Ts, description):
    """Balance (A, B, C), dropping modes too weak to be balanced (non-minimal)."""
    Ab, Bb, Cb, hsv = balanced_realization(A, B, C)
    keep = hsv > hsv[0] * 1e-12
    if not np.all(keep):
        n = int(keep.sum())
        Ab, Bb, Cb = Ab[:n, :n], Bb[:n], Cb[:, :n]
    return AxisModel(name, Ab, Bb, Cb, delay, Ts, description)


def _residue_refit(A, f, G, Ts, nd, band_Hz, out_of_band_weight):
    """Stabilised poles of A with residues refitted by linear least squares (A fixed)."""
    real, cplx = _split_poles(stabilize(np.linalg.eigvals(A)))
    z = np.exp(2j * np.pi * f * Ts)
    w = _fit_weights(f, G, band_Hz, out_of_band_weight)
    theta, _ = _residues(real, cplx, z, nd, G, w)
    return _modal_ss(real, cplx, theta)


# ----------------------------------------------------------------- the whole thing

def identify_axis(frf, order=12, delay_samples=10, *, Ts_s=None, name="x", band_Hz=DEFAULT_BAND_HZ,
                  refine=True, n_impulse=8192, hankel_size=None, out_of_band_weight=0.1):
    """Identify one stage axis from its FRF (paper Section II): delay removal, inverse
    FFT, ERA, truncation, optional least-squares refinement, balancing, delay added back.

    Parameters
    ----------
    frf : MeasuredFRF
        Measured (or swept-sine simulated) FRF, control V to sensor V, delay included.
    order : int or "auto", optional
        Order of the delay-free part (the paper: 12 for x, 16 for y); "auto" takes
        :func:`suggest_order` of the Hankel singular values.
    delay_samples : int, optional
        Known input delay ``n_d`` (>= 1; the paper: 10 at 25 kHz). The delay-free part
        is strictly proper (D = 0) whatever ``n_d`` is.
    Ts_s : float, optional
        Sample period, seconds; default ``frf.Ts_s``.
    name : str, optional
        Axis name of the result.
    band_Hz : (float, float), optional
        Band of the fit (full weight) and of the reported error statistics.
    refine : bool, optional
        Apply :func:`refine_modal_fit` (recommended; without it the ERA model is only
        stabilised and its residues refitted if it had unstable poles).
    n_impulse : int, optional
        Length of the impulse response for the ERA (see :func:`impulse_from_frf`).
    hankel_size : int, optional
        Rows and columns of the Hankel matrix (see :func:`era`).
    out_of_band_weight : float, optional
        See :func:`refine_modal_fit`.

    Returns
    -------
    Identification

    References
    ----------
    Braker & Pao, Section II and eq. (1); Juang & Pappa 1985.
    """
    if not isinstance(frf, MeasuredFRF):
        raise InputError("frf must be a MeasuredFRF (see afmscan.stage.frf_io.load_frf)")
    Ts = float(Ts_s) if Ts_s is not None else frf.Ts_s
    f, G = _check_frf(frf.freqs_Hz, frf.response, Ts)
    if int(delay_samples) != delay_samples or delay_samples < 1:
        raise InputError(f"delay_samples must be an integer >= 1 (the shift register of eq. 1), "
                         f"got {delay_samples!r}")
    nd = int(delay_samples)
    if not (order == "auto" or (isinstance(order, (int, np.integer)) and order >= 1)):
        raise InputError(f"order must be a positive integer or 'auto', got {order!r}")
    b0, b1 = (float(v) for v in band_Hz)
    if not 0 <= b0 < b1:
        raise InputError(f"band_Hz must be (low, high) with 0 <= low < high, got {band_Hz!r}")
    if not np.any((f >= b0) & (f <= b1)):
        raise InputError(f"no FRF points inside the band {b0:g}-{b1:g} Hz")
    band = (b0, b1)

    H = remove_delay(f, G, nd, Ts)
    h = impulse_from_frf(f, H, Ts, n_impulse)
    if order == "auto":
        order = suggest_order(era(h, 1, hankel_size, hankel_size).singular_values)
    er = era(h, order, hankel_size, hankel_size)
    A, B, C = er.A, er.B, er.C
    if np.max(np.abs(np.linalg.eigvals(A))) >= 0.9999:
        A, B, C = _residue_refit(np.asarray(A), f, G, Ts, nd, band, out_of_band_weight)
    era_axis = _balanced_axis(name, A, B, C, nd, Ts, "ERA (Juang & Pappa 1985)")
    if refine:
        Ar, Br, Cr = refine_modal_fit(A, B, C, f, G, Ts, nd, band, out_of_band_weight)
        axis = _balanced_axis(name, Ar, Br, Cr, nd, Ts, "ERA + least-squares refinement")
    else:
        axis = era_axis
    err = relative_error_stats(axis.frequency_response(f), G, f, band)
    era_err = relative_error_stats(era_axis.frequency_response(f), G, f, band)
    return Identification(axis, frf, er, era_axis, err, era_err, bool(refine), band, int(n_impulse))


def with_axis(model, axis):
    """``model`` with ``axis`` added, or replacing the axis of the same name.

    This is how axes identified one at a time become one multi-axis model of eq. (1)
    (e.g. an identified y axis added to a model holding the identified x axis); the
    limits (``du_max_V``, ``u_max_V``, ``sensor_m_per_V``) are those of ``model``.

    Parameters
    ----------
    model : StageModel
    axis : AxisModel
        Must have the sample period of ``model``.

    Returns
    -------
    StageModel
    """
    if not isinstance(model, StageModel) or not isinstance(axis, AxisModel):
        raise InputError("with_axis needs a StageModel and an AxisModel")
    if axis.Ts_s != model.Ts_s:
        raise InputError(f"the axis has Ts = {axis.Ts_s:g} s but the model {model.Ts_s:g} s")
    axes = [axis if a.name == axis.name else a for a in model.axes]
    if axis.name not in model.axis_names:
        axes.append(axis)
    return assemble_stage(axes, model.du_max_V, model.u_max_V, model.sensor_m_per_V)


def compare_resonances(identified, reference, zeta_max=0.3):
    """Match each lightly damped mode of ``reference`` to the nearest one of ``identified``.

    Parameters
    ----------
    identified, reference : AxisModel
    zeta_max : float, optional
        Modes with damping ratio below this are "lightly damped".

    Returns
    -------
    list of dict
        Per reference mode: ``reference_Hz``, ``reference_damping``, ``identified_Hz``,
        ``identified_damping``, ``rel_error`` (relative frequency error).
    """
    ref = [(f, z) for f, z in axis_modes(reference.A, reference.Ts_s) if z < zeta_max]
    idm = [(f, z) for f, z in axis_modes(identified.A, identified.Ts_s) if z < zeta_max]
    out = []
    for f, z in ref:
        if idm:
            fi, zi = min(idm, key=lambda m: abs(m[0] - f))
            out.append({"reference_Hz": float(f), "reference_damping": float(z),
                        "identified_Hz": float(fi), "identified_damping": float(zi),
                        "rel_error": float(abs(fi - f) / f)})
        else:
            out.append({"reference_Hz": float(f), "reference_damping": float(z),
                        "identified_Hz": None, "identified_damping": None, "rel_error": None})
    return out


def identify_simulated(model=None, axis="x", order=None, delay_samples=None, seed=0,
                       truth_config=None, **sweep_kw):
    """Swept sine on the truth plant of ``model``, then :func:`identify_axis`.

    Parameters
    ----------
    model : StageModel, optional
        Control model whose truth plant is measured; default the built-in NPXY100A.
    axis : str, optional
        Which axis to measure.
    order : int, optional
        Identified order; default the model's order for that axis.
    delay_samples : int, optional
        Known delay; default the model's.
    seed : int, optional
        Seed of the truth plant's drift and noise.
    truth_config : TruthConfig, optional
    **sweep_kw
        Passed to :func:`~afmscan.stage.swept_sine.swept_sine_frf`.

    Returns
    -------
    identification : Identification
    sweep : SweptSineResult
    truth : TruthPlant
    """
    model = model if model is not None else npxy100a()
    ref = model.axis(axis)
    truth = truth_plant(model, truth_config)
    sweep = swept_sine_frf(truth, axis=axis, seed=seed, **sweep_kw)
    ident = identify_axis(sweep.frf, order if order is not None else ref.order,
                          delay_samples if delay_samples is not None else ref.delay_samples,
                          name=ref.name)
    return ident, sweep, truth
