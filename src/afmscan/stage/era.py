"""The first steps of a stage axis's identification: FRF -> delay removed -> impulse response -> ERA.

Steps 2-4 of :mod:`afmscan.stage.ident`'s pipeline (the paper's Section II): remove the known
input delay (:func:`remove_delay`), an inverse FFT of the FRF interpolated onto a uniform grid up
to Nyquist (:func:`impulse_from_frf`), and the eigensystem realisation algorithm (:func:`era`,
Juang & Pappa 1985) with its order chosen from the Hankel singular values (:func:`suggest_order`).

References
----------
R. A. Braker and L. Y. Pao, "An application of the fast gradient method to model
predictive control of an AFM x-y stage", Section II and eq. (1).

J.-N. Juang and R. S. Pappa, "An eigensystem realization algorithm for modal parameter
identification and model reduction", J. Guidance, Control, and Dynamics 8(5):620-627,
1985.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from .._shared.errors import InputError
from .axis import _readonly as _ro

__all__ = ["EraResult", "remove_delay", "impulse_from_frf", "era", "suggest_order"]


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
