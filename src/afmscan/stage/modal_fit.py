"""Least-squares refinement of a realised stage axis on its FRF, by its modal parameters.

Step 5 of :mod:`afmscan.stage.ident`'s pipeline: poles (reflected inside the unit circle by
:func:`stabilize`) by Gauss-Newton, residues (B and C with A fixed) by linear least squares at
every step (variable projection), relative error on the measured (log-spaced) frequencies
(:func:`refine_modal_fit`).

References
----------
G. H. Golub and V. Pereyra, "The differentiation of pseudo-inverses and nonlinear least
squares problems whose variables separate", SIAM J. Numer. Anal. 10(2):413-432, 1973
(variable projection).
"""

from __future__ import annotations

import numpy as np
from scipy import linalg, optimize

from .._shared.errors import InputError
from .era import _check_frf

__all__ = ["DEFAULT_BAND_HZ", "stabilize", "refine_modal_fit"]

#: Band of the fit and of its error statistics, Hz.
DEFAULT_BAND_HZ = (10.0, 5000.0)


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


def _residue_refit(A, f, G, Ts, nd, band_Hz, out_of_band_weight):
    """Stabilised poles of A with residues refitted by linear least squares (A fixed)."""
    real, cplx = _split_poles(stabilize(np.linalg.eigvals(A)))
    z = np.exp(2j * np.pi * f * Ts)
    w = _fit_weights(f, G, band_Hz, out_of_band_weight)
    theta, _ = _residues(real, cplx, z, nd, G, w)
    return _modal_ss(real, cplx, theta)
