"""Total-variation reconstruction, alone or combined with DCT sparsity (ADMM).

* :func:`tv_reconstruct` — ``min 1/2 ||A x - b||² + λ_tv TV(x)``, with isotropic TV or
  the vertical-only variant (differences between scan lines only);
* :func:`bp_tv` — ``min 1/2 ||A x - b||² + λ ||w ∘ D x||_1 + λ_tv TV(x)``, the DCT + TV
  combination used on μ-path data (DCT + vertical TV in the μ-path hardware work).

Both are solved by the same ADMM (:mod:`afmscan.recon._admm`), whose linear step the DCT
diagonalises, so a 512 x 512 image costs about 200 DCT pairs.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from ._admm import RHO_SCALE, admm
from .noise import _default_weight_op, _scale_op
from .offgrid import sample_operator
from .operators import frequency_weights

__all__ = ["tv_reconstruct", "bp_tv", "TV_RATIO"]

#: Default TV weight as a fraction of λ. On smooth images ``||∇x||_2 = 2 ||w ∘ D x||_2``
#: (frequency weights), so λ/2 puts TV on the same footing as the weighted DCT term.
TV_RATIO = 0.5

_MODES = {"isotropic": "both", "vertical": "vertical"}


def _direction(mode):
    try:
        return _MODES[mode]
    except KeyError:
        raise InputError(f"mode must be 'isotropic' or 'vertical', got {mode!r}") from None


def _check(n_iter, tol, rho):
    if int(n_iter) != n_iter or n_iter < 1:
        raise InputError(f"n_iter must be a positive integer, got {n_iter!r}")
    if not (tol >= 0):
        raise InputError(f"tol must be >= 0, got {tol!r}")
    if rho is not None and (len(rho) != 3 or not all(r > 0 for r in rho)):
        raise InputError(f"rho must be three positive numbers, got {rho!r}")


def _solve(values, rows, cols, shape, *, mode, lam, noise_m, tv_ratio, lam_dct_on, weights,
           n_iter, tol, rho, dtype, operator="bilinear", backend="numba"):
    _direction(mode)
    _check(n_iter, tol, rho)
    op = sample_operator(values, rows, cols, shape, operator)
    return _fit(op, mode=mode, lam=lam, noise_m=noise_m, tv_ratio=tv_ratio, lam_dct_on=lam_dct_on,
                weights=weights, n_iter=n_iter, tol=tol, rho=rho, dtype=dtype, backend=backend)


def _fit(op, *, mode="isotropic", lam=None, noise_m=None, tv_ratio=TV_RATIO, lam_dct_on=True,
         weights="frequency", n_iter=200, tol=1e-4, rho=None, dtype=np.float32, backend="numba",
         x0=None, rho_scale=RHO_SCALE):
    """The TV / DCT + TV ADMM on a built operator (metres in and out; ``x0`` in metres;
    ``rho_scale`` replaces :data:`._admm.RHO_SCALE` when ``rho`` is None)."""
    direction = _direction(mode)
    if not (tv_ratio > 0):
        raise InputError(f"tv_ratio must be > 0, got {tv_ratio!r}")
    if op.is_complete:
        return op.image()
    offset, scale = _scale_op(op)
    lam_n = _default_weight_op(op, scale, noise_m) if lam is None else float(lam)
    if not (lam_n > 0):
        raise InputError(f"lam must be > 0, got {lam!r}")
    dtype = np.dtype(dtype).type
    w = frequency_weights(op.shape, weights, dtype=dtype) if lam_dct_on else None
    y = ((op.values - offset) / scale).astype(dtype)
    if rho is None:
        rho = tuple(k * lam_n for k in rho_scale)
    x0n = None if x0 is None else ((np.asarray(x0, np.float64) - offset) / scale)
    x = admm(y, op, op.shape, lam_tv=tv_ratio * lam_n,
             lam_dct=lam_n if lam_dct_on else 0.0, w=w, direction=direction, rho=rho,
             n_iter=int(n_iter), tol=float(tol), dtype=dtype, backend=backend, x0=x0n)
    return x.astype(np.float64) * scale + offset


def tv_reconstruct(values, rows, cols, shape, *, mode="isotropic", lam=None, noise_m=None,
                   tv_ratio=TV_RATIO, n_iter=200, tol=1e-4, rho=None, dtype=np.float32,
                   operator="bilinear"):
    """Reconstruct an image by total-variation regularised least squares.

    Solves ``min_x 1/2 ||A x - b||² + tv_ratio λ TV(x)`` by ADMM, where ``TV`` is the
    isotropic total variation ``Σ sqrt((∂y x)² + (∂x x)²)`` or, for ``mode="vertical"``,
    ``Σ |∂y x|`` (differences between consecutive scan lines only).

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights in metres.
    rows, cols : array_like, shape (n,)
        Where they were measured, in pixel units (fractional allowed; see
        :func:`afmscan.recon.offgrid.sample_operator`).
    shape : tuple of int
        ``(rows, cols)`` of the output image.
    mode : {"isotropic", "vertical"}
    lam : float, optional
        Regularisation weight λ as a fraction of the measured height range. Default: the
        estimated noise level over the range, at least 1e-3 (see
        :func:`afmscan.recon.noise.estimate_noise`).
    noise_m : float, optional
        Known noise standard deviation in metres, used for the default λ.
    tv_ratio : float
        TV weight as a fraction of λ (default ``TV_RATIO`` = 0.5).
    n_iter : int
        Maximum ADMM iterations (default 200).
    tol : float
        Stop when the image changes by less than ``tol`` relative (default 1e-4).
    rho : tuple of 3 floats, optional
        ADMM penalties (ρ_u, ρ_d, ρ_c) in normalised units; they change the speed, not the
        answer. Default ``λ * RHO_SCALE`` = λ (3, 10, 10).
    dtype : numpy dtype
        Working precision (default float32, on heights scaled to unit range).
    operator : {"bilinear", "nearest"}
        Forward operator: bilinear interpolation at the measured positions (default), or
        rounding to the nearest pixel.

    Returns
    -------
    ndarray of float64, shape ``shape``
        The reconstructed heights, metres. A complete raster is returned as measured.

    References
    ----------
    .. [1] L. I. Rudin, S. Osher and E. Fatemi, "Nonlinear total variation based noise
       removal algorithms", Physica D 60, 259-268, 1992.
    .. [2] T. Goldstein and S. Osher, "The split Bregman method for L1-regularized
       problems", SIAM J. Imaging Sci. 2(2), 323-343, 2009.
    .. [3] S. Boyd, N. Parikh, E. Chu, B. Peleato and J. Eckstein, "Distributed
       optimization and statistical learning via the alternating direction method of
       multipliers", Found. Trends Mach. Learn. 3(1), 1-122, 2011.
    """
    return _solve(values, rows, cols, shape, mode=mode, lam=lam, noise_m=noise_m,
                  tv_ratio=tv_ratio, lam_dct_on=False, weights="uniform", n_iter=n_iter,
                  tol=tol, rho=rho, dtype=dtype, operator=operator)


def bp_tv(values, rows, cols, shape, *, mode="vertical", lam=None, noise_m=None,
          tv_ratio=TV_RATIO, weights="frequency", n_iter=200, tol=1e-4, rho=None,
          dtype=np.float32, operator="bilinear"):
    """Reconstruct an image with DCT sparsity plus total variation.

    Solves ``min_x 1/2 ||A x - b||² + λ ||w ∘ D x||_1 + tv_ratio λ TV(x)`` by ADMM, with
    ``D`` the orthonormal 2-D DCT. With ``mode="vertical"`` the TV term only penalises
    jumps between scan lines, the streaks that horizontal μ-paths leave behind.

    Parameters
    ----------
    values, rows, cols, shape
        As in :func:`tv_reconstruct`.
    mode : {"vertical", "isotropic"}
        TV variant (default ``"vertical"``).
    lam : float, optional
        DCT weight λ as a fraction of the measured height range; default the estimated
        noise level over the range, at least 1e-3.
    noise_m : float, optional
        Known noise standard deviation in metres, used for the default λ.
    tv_ratio : float
        TV weight as a fraction of λ (default 0.5).
    weights : {"frequency", "uniform"}
        DCT ℓ1 weights (:func:`afmscan.recon.operators.frequency_weights`).
    n_iter, tol, rho, dtype, operator
        As in :func:`tv_reconstruct`.

    Returns
    -------
    ndarray of float64, shape ``shape``
        The reconstructed heights, metres. A complete raster is returned as measured.

    References
    ----------
    .. [1] R. A. Braker, Y. Luo, L. Y. Pao and S. B. Andersson, "Hardware demonstration of
       atomic force microscopy imaging via compressive sensing and μ-path scans",
       Proc. American Control Conference, 2018.
    .. [2] T. Goldstein and S. Osher, "The split Bregman method for L1-regularized
       problems", SIAM J. Imaging Sci. 2(2), 323-343, 2009.
    """
    return _solve(values, rows, cols, shape, mode=mode, lam=lam, noise_m=noise_m,
                  tv_ratio=tv_ratio, lam_dct_on=True, weights=weights, n_iter=n_iter,
                  tol=tol, rho=rho, dtype=dtype, operator=operator)
