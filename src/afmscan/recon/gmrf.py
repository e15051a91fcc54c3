"""Gaussian Markov random field reconstruction with a per-pixel posterior standard deviation.

The model. The image ``x`` (heights about the samples' mean) has the SPDE form of a Matérn
field with smoothness ``α = 2`` (ν = 1 in two dimensions) as its prior,

    x ~ N(0, Q^{-1}),   Q = τ (κ² + Δ_N)²,

``Δ_N = ∇^T ∇`` the Neumann Laplacian of the pixel grid (Lindgren, Rue and Lindström 2011);
``κ`` (1/px) sets the range ``ρ = √(8ν)/κ = √8/κ`` px (where the correlation has fallen to
about 0.13) and ``τ`` the variance (the marginal standard deviation is about
``(4π κ² τ)^{-1/2}`` away from the borders, twice the variance on an edge). The samples are
``y = A x + σ_n ε`` with ``A`` the bilinear forward operator of :mod:`.offgrid` (the one
:mod:`.thin_plate` uses) and white noise ``ε``. The posterior mean solves

    (A^T A / σ_n² + Q) x = A^T y / σ_n²,  i.e.  (A^T A + λ (κ² + Δ_N)²) x = A^T y,
    λ = σ_n² τ,

which is :mod:`.thin_plate`'s system with the Laplacian energy ``Δ_N²`` replaced by
``(κ² + Δ_N)²`` (:func:`.thin_plate.matern_energy`: the same separable band structure, so
the same multigrid-preconditioned CG and kernels solve it; ``κ -> 0`` is the Laplacian-energy
thin-plate spline). The posterior covariance is ``σ_n² K^{-1}``, ``K`` that system's matrix.

Fitting the hyper-parameters: the **marginal likelihood**, exact, on a window. With
``λ`` and ``κ`` given, the overall scale has a closed-form maximum: ``y ~ N(0, σ_n² C)``,
``C = I + A (λ Q̃)^{-1} A^T`` (``Q̃ = (κ² + Δ_N)²``), and by the Woodbury identity
``y^T C^{-1} y = y^T (y - A μ)`` with ``μ`` the posterior mean, so ``σ̂_n² = y^T (y - A μ) / n``
and ``τ̂ = λ / σ̂_n²``. What remains, ``-2 log L = n log σ̂_n² + log det K - log det(λ Q̃)``
(Sylvester: ``det C = det K / det(λ Q̃)``; ``log det Q̃`` exact from the DCT eigenvalues of
``Δ_N``), is minimised over ``(κ, λ)`` on the samples inside a window of :data:`ML_PIXELS` pixels at
full resolution (of the windows half a window apart, the one with the most samples), ``log det K`` from a banded Cholesky
factor (:func:`_neg_loglik`; a sparse LU where that cannot run): ranges a factor 2 apart (:data:`RANGE_STEPS` times the mean
sample spacing), then the smoothings :data:`SMOOTHINGS` at the best range, then the ranges
a factor √2 and the smoothings a factor √10 either side. Each grid is searched by a walk
downhill (:func:`_descend`) from 4 spacings and from the spline's smoothing, which finds
the grid's minimum where the profile is unimodal along it (it was on the tests' draws and
on ``research/recon27/gmrf_fit_check.py``'s cases: the same range and smoothing as the
full grids, in 9 evaluations instead of 14). Why not held-out samples: the posterior *mean* hardly depends on
the range beyond a few sample spacings (on a prior draw, 256², range 16 px, the held-out
RMS of every range from 12 to 200 px agreed to 0.3 %, and the hold-out picked 25 px), while
the *standard deviation* does, so held-out RMS cannot fit what the uncertainty needs; the
likelihood has a clear minimum (at 12.6 px there). Why exact on a window and not a
stochastic log-determinant on the whole grid: a Hutchinson / Lanczos estimate needs tens
of Krylov runs per ``(κ, λ)`` with a noise of the size of the differences between
neighbouring ranges; the window keeps the pixel scale (a coarsened grid did not: the range
came out 1.3-1.8x off, the unresolved detail read as noise) and costs 0.03-0.04 s per
evaluation. Its price: only the window's samples inform ``κ`` and ``λ`` (about 900 at 10 %),
ranges comparable to the window (96 px) are not resolved, and a map whose character changes
across the field is fitted to that window. A noise well below the prior's own pixel-to-pixel
variation is not identifiable (on a prior draw of range 16 px with a noise of 2 % of the
field's std, ``-2 log L`` changed by about 1 between no noise and ten times the true noise,
on all 6 500 samples): the fit then took ``σ_n`` near zero in 6 of 8 draws (random and
μ-path samples, 4 seeds) and the std at the sampled pixels is too small (0.58-0.63 / 0.84-0.87
within ±1σ / ±2σ over all pixels), while the unsampled pixels stay calibrated (0.64-0.69 /
0.93-0.95). Give ``noise_m`` when the noise is known.

The standard deviation. Perturbation-optimisation samples (Papandreou and Yuille 2010;
Orieux, Féron and Giovannelli 2012): ``K^{-1} (A^T ε₁ + √λ (κ² + Δ_N) ε₂)`` with white
``ε₁`` (per sample) and ``ε₂`` (per pixel) has covariance exactly ``K^{-1}`` (``√λ (κ² + Δ_N) ε₂``
has covariance ``λ Q̃``), so ``σ̂_n`` times it is a draw of the posterior error. Each draw is
one more solve with the same ``K`` (the hierarchy built once); the per-pixel standard
deviation is the RMS of ``n_samples`` draws (their mean is known to be zero), whose relative
Monte-Carlo standard error is ``1/√(2 n_samples)`` (chi distribution), reported with it.
The std is the plug-in one: it holds the fitted ``κ``, ``λ``, ``σ_n`` and the level (the
samples' mean) fixed, so it leaves out their uncertainty.

References
----------
.. [1] F. Lindgren, H. Rue and J. Lindström, "An explicit link between Gaussian fields and
   Gaussian Markov random fields: the stochastic partial differential equation approach",
   J. R. Statist. Soc. B 73, 2011.
.. [2] G. Papandreou and A. Yuille, "Gaussian sampling by local perturbations", NIPS 2010.
.. [3] F. Orieux, O. Féron and J.-F. Giovannelli, "Sampling high-dimensional Gaussian
   distributions for general linear inverse problems", IEEE Signal Process. Lett. 19, 2012.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from .._shared.errors import InputError
from .thin_plate import SMOOTHING, TOL, _MGSolver, matern_energy
from .offgrid import sample_operator
from .operators import dct2, gradient, gradient_adjoint, idct2, laplacian_eigenvalues
from .thin_plate import _data_stencil, _laplacian2_matrix, _stencil_matrix
from scipy import linalg, sparse
from scipy.sparse.linalg import splu
from threadpoolctl import ThreadpoolController

__all__ = ["gmrf", "sample_prior", "range_to_kappa", "kappa_to_range", "N_SAMPLES",
           "RANGE_STEPS", "SMOOTHINGS", "SAMPLE_TOL", "ML_PIXELS"]

#: Perturbation-optimisation draws for the standard deviation (relative Monte-Carlo error
#: of the std ``1/√(2·15)`` = 18 %). 20 until the held-out calibration of σ
#: (:mod:`.sigma_calibration`) was added: 16 paid for its refit (512² μ-paths, loaded machine:
#: 2.15 s CPU with 20 draws and the calibration, 1.91 s with 16, 1.88-1.99 s for 20 without it);
#: 15 since the calibration holds out every 5th path instead of every 8th (stop 35; best of 3,
#: interleaved, load 6-10: every 8th with 16 draws 2.34 / 1.74 s, every 5th with 16 draws
#: 2.14 / 1.91 s against 2.06 / 1.85 in a second run, with 15 draws 2.29 / 1.76 s; μ-paths / random).
N_SAMPLES = 15

#: Ranges of the likelihood's first grid, as multiples of the mean sample spacing ``√(H W / n)`` px
#: (a factor 2 apart; refined to √2 about the best).
RANGE_STEPS = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0)

#: Smoothings ``λ / d̄`` (as :func:`.thin_plate.thin_plate`'s ``smoothing``) tried at the best
#: range; the first search runs at the spline's default :data:`.thin_plate.SMOOTHING`.
SMOOTHINGS = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)

#: The marginal likelihood is evaluated exactly (banded Cholesky) on the samples in a window of at
#: most this many pixels, at full resolution.
ML_PIXELS = 96 * 96

#: Margin (px a side) of the likelihood's grid around the window, without samples.
ML_MARGIN_PX = 0

#: Relative tolerance of the perturbed solves. A truncated CG draw falls short of the exact
#: one, so the std is biased low: on ``research/recon27/gmrf_fit_check.py``'s 512² cases
#: (range 18 px fitted) the mean std was 0.12 % (random, 4 iterations a draw instead of 5
#: at 1e-3) and 0.20 % (μ-paths, 5 iterations, as at 1e-3) below 1e-5's, against the std's
#: Monte-Carlo error of ``1/√(2·20)`` = 16 % a pixel and a seed-to-seed spread of the mean
#: std of 0.1-0.2 %; the fraction within ±1σ moved by 0.0002 at most (seed spread
#: 0.0004-0.0006). 3e-3 moved the μ-path one by 0.002 (5 seed spreads), 1e-2 by 0.008.
SAMPLE_TOL = 2e-3


def range_to_kappa(range_px):
    """κ (1/px) of a Matérn (ν = 1) field of range ``range_px``: ``κ = √8 / ρ``.

    Examples
    --------
    >>> round(range_to_kappa(kappa_to_range(0.25)), 12)
    0.25
    """
    return float(np.sqrt(8.0) / range_px)


def kappa_to_range(kappa):
    """The range ``√8 / κ`` (px) of κ (1/px); inf for κ = 0."""
    return float("inf") if kappa == 0 else float(np.sqrt(8.0) / kappa)


def sample_prior(shape, kappa, tau, seed=0):
    """A draw of the prior ``N(0, (τ (κ² + Δ_N)²)^{-1})`` on the grid (exact, by the DCT).

    ``Δ_N`` is diagonal in the orthonormal DCT-II basis (:func:`.operators.laplacian_eigenvalues`),
    so ``x = τ^{-1/2} (κ² + Δ_N)^{-1} ε`` is one forward and one inverse transform.

    Parameters
    ----------
    shape : tuple of int
    kappa : float
        κ in 1/px, > 0.
    tau : float
        Precision scale, > 0 (units of 1/height²).
    seed : int

    Returns
    -------
    ndarray of float64, shape ``shape``

    Examples
    --------
    >>> x = sample_prior((64, 64), 0.3, 1.0, seed=1)
    >>> x.shape
    (64, 64)
    """
    if not (kappa > 0 and tau > 0):
        raise InputError(f"kappa and tau must be > 0, got {kappa!r}, {tau!r}")
    rng = np.random.default_rng(seed)
    e = dct2(rng.standard_normal(tuple(shape)))
    return idct2(e / (kappa * kappa + laplacian_eigenvalues(shape))) / np.sqrt(tau)


def _check(range_px, smoothing, n_samples, noise_m):
    if range_px is not None and not (range_px > 0 and np.isfinite(range_px)):
        raise InputError(f"range_px must be a positive number, got {range_px!r}")
    if smoothing is not None and not (smoothing > 0 and np.isfinite(smoothing)):
        raise InputError(f"smoothing must be a positive number, got {smoothing!r}")
    if noise_m is not None and not (noise_m > 0 and np.isfinite(noise_m)):
        raise InputError(f"noise_m must be a positive number of metres, got {noise_m!r}")
    if isinstance(n_samples, bool) or int(n_samples) != n_samples or not (
            n_samples == 0 or 2 <= n_samples <= 1000):
        raise InputError(f"n_samples must be 0 or an integer in [2, 1000], got {n_samples!r}")


def gmrf(values, rows, cols, shape, *, operator="bilinear", range_px=None, smoothing=None,
         noise_m=None, n_samples=N_SAMPLES, n_iter=80, tol=TOL,
         dtype=np.float32, backend="numba", seed=0, return_info=False):
    """Posterior mean of a Matérn (SPDE) GMRF and its per-pixel posterior standard deviation.

    See the module docstring for the model, the fit of ``κ``, ``λ = σ_n² τ`` and the scale
    (marginal likelihood) and the perturbation-optimisation standard deviation.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights in metres.
    rows, cols : array_like, shape (n,)
        Where, in pixel units (fractional allowed).
    shape : tuple of int
        ``(rows, cols)`` of the output image.
    operator : {"bilinear", "nearest"}
        Forward operator (:func:`.offgrid.sample_operator`).
    range_px : float, optional
        The prior's range ``√8/κ`` in px; fitted by the marginal likelihood when not given.
    smoothing : float, optional
        ``λ / d̄`` (``d̄ = n / (H W)``), as in :func:`.thin_plate.thin_plate`; fitted when not
        given. With both given only the scale (``σ_n``, ``τ``) is fitted.
    noise_m : float, optional
        Known noise standard deviation, metres: ``σ_n`` is then not fitted (the likelihood
        is maximised over ``κ`` and ``λ = σ_n² τ`` with it fixed).
    n_samples : int
        Perturbation-optimisation draws of the standard deviation (default
        :data:`N_SAMPLES`); 0 gives the mean alone (the std all zeros: a refit whose std
        is not needed, as :mod:`.sigma_calibration`'s).
    n_iter, tol : int, float
        PCG iterations at most and relative tolerance of the posterior-mean solve.
    dtype, backend
        As :func:`.thin_plate.thin_plate`.
    seed : int
        Seeds the draws (same seed, same samples: same answer).
    return_info : bool
        Also return the info dict.

    Returns
    -------
    image : ndarray of float64, shape ``shape``
        The posterior mean, metres.
    info : dict, only with ``return_info``
        ``uncertainty_m`` (per-pixel posterior std, metres), ``uncertainty_rel_mc_error``
        (its relative Monte-Carlo standard error), ``kappa_per_px``, ``range_px``,
        ``smoothing``, ``lam`` (λ in the solver's units), ``sigma_n_m`` (fitted noise std),
        ``tau_per_m2`` (precision scale), ``prior_std_m`` (the prior's marginal std
        ``(4π κ² τ)^{-1/2}``), ``mean_m`` (the prior's mean: the samples' mean),
        ``fit`` (the likelihood window's shape, its number of samples and the ``table`` of
        every ``(range_px, smoothing, neg2_loglik)`` evaluated; empty when both were given;
        ``smoothing_fitted`` and ``smoothing_raised`` when the smoothing was raised a decade
        at a time, up to :data:`.thin_plate.SMOOTHING`, because the mean's CG did not
        converge within ``n_iter``),
        ``n_samples``, ``iterations`` (PCG, all solves) and ``time_s``.

    Raises
    ------
    InputError
        Bad samples (see :func:`.offgrid.sample_operator`), fewer than 8 samples in the
        likelihood window when hyper-parameters are fitted, or a bad option.

    Examples
    --------
    >>> import numpy as np
    >>> z = sample_prior((48, 48), range_to_kappa(12.0), 1.0, seed=0)
    >>> m = np.random.default_rng(0).random(z.shape) < 0.2
    >>> r, c = np.nonzero(m)
    >>> x, info = gmrf(z[m], r, c, z.shape, return_info=True)
    >>> x.shape, info["uncertainty_m"].shape
    ((48, 48), (48, 48))
    >>> bool(info["uncertainty_m"][m].mean() < info["uncertainty_m"][~m].mean())
    True
    """
    t0 = time.perf_counter()
    _check(range_px, smoothing, n_samples, noise_m)
    dtype = np.dtype(dtype).type
    op = sample_operator(values, rows, cols, shape, operator)
    h, w = op.shape
    if op.is_complete:
        img = op.image()
        return (img, _info(np.zeros(op.shape), n_samples, 0.0, range_px, smoothing, 0.0, 0.0,
                           float(img.mean()), {"kind": "none"}, 0, t0)) if return_info else img
    offset = float(np.mean(op.values))
    span = float(np.ptp(op.values))
    scale = span if span > 0 else 1.0
    y = (op.values - offset) / scale
    spacing = float(np.sqrt(h * w / op.n))
    known = None if noise_m is None else (float(noise_m) / scale) ** 2

    with _one_blas_thread():
        return _gmrf(op, y, offset, scale, spacing, known, range_px, smoothing, n_samples,
                     n_iter, tol, dtype, backend, seed, return_info, t0)


def _gmrf(op, y, offset, scale, spacing, known, range_px, smoothing, n_samples, n_iter, tol,
          dtype, backend, seed, return_info, t0):
    """:func:`gmrf` on the scaled samples ``y`` of ``op``."""
    hold = {}
    if range_px is None or smoothing is None:
        range_px, smoothing, hold = _fit_hyper(op, y, spacing, range_px, smoothing, known)
    kappa = range_to_kappa(range_px)
    fitted_smoothing = float(smoothing)
    its = 0
    while True:
        solver = _MGSolver(op, float(smoothing), dtype, backend, energy=matern_energy(kappa))
        mu, it = solver.solve(op.adjoint(y), n_iter, tol)
        its += it
        # the fit may choose a smoothing so small that the preconditioned CG does not converge
        # (dense μ-path samples of a real raster, likelihood flat below 1e-3: CG ran 80
        # iterations and diverged to 25x the data's range); then the smoothing is raised a
        # decade at a time up to the spline's default, which converges
        if it < n_iter or smoothing >= SMOOTHING:
            break
        smoothing = min(float(smoothing) * 10.0, SMOOTHING)
    if smoothing != fitted_smoothing:
        hold = {**hold, "smoothing_fitted": fitted_smoothing, "smoothing_raised": True}
    lam = solver.lam
    sigma2 = (max(float(np.dot(y, y - op.forward(mu))) / op.n, 0.0) if known is None
              else known)
    # the draws: K^{-1} (A^T e1 + sqrt(lam) (kappa^2 + Lap) e2), covariance K^{-1}
    rng = np.random.default_rng([int(seed), 27])
    acc = np.zeros(op.shape)
    k2 = kappa * kappa
    for _ in range(int(n_samples)):
        e2 = rng.standard_normal(op.shape)
        rhs = op.adjoint(rng.standard_normal(op.n)) + np.sqrt(lam) * (
            k2 * e2 + gradient_adjoint(gradient(e2)))
        d, it = solver.solve(rhs, n_iter, SAMPLE_TOL)
        its += it
        acc += d * d
    std = np.sqrt(sigma2 * acc / n_samples) * scale if n_samples else acc
    image = mu * scale + offset
    if not return_info:
        return image
    sigma_n = np.sqrt(sigma2) * scale
    tau = lam / sigma2 / scale ** 2 if sigma2 > 0 else float("inf")
    return image, _info(std, n_samples, kappa, range_px, smoothing, lam, sigma_n, offset, hold,
                        its, t0, tau)


def _info(std, n_samples, kappa, range_px, smoothing, lam, sigma_n, mean, hold, its, t0,
          tau=float("nan")):
    prior = (float(1.0 / np.sqrt(4.0 * np.pi * kappa * kappa * tau))
             if kappa > 0 and np.isfinite(tau) and tau > 0 else float("nan"))
    return {"uncertainty_m": std,
            "uncertainty_rel_mc_error": float(1.0 / np.sqrt(2.0 * n_samples)) if n_samples else float("nan"),
            "kappa_per_px": float(kappa),
            "range_px": float("nan") if range_px is None else float(range_px),
            "smoothing": float("nan") if smoothing is None else float(smoothing),
            "lam": float(lam), "sigma_n_m": float(sigma_n), "tau_per_m2": float(tau),
            "prior_std_m": prior, "mean_m": float(mean), "fit": hold,
            "n_samples": int(n_samples), "iterations": int(its),
            "time_s": time.perf_counter() - t0}


def _window(op, y, max_pixels, margin):
    """The samples inside a window of at most ``max_pixels`` pixels (full resolution,
    positions shifted) on that window's grid widened by ``margin`` px a side (no samples
    there: the prior's Neumann border kept away from the data). The window is the one with
    the most samples among those a half window apart (ties: the most central)."""
    h, w = op.shape
    bh = min(h, int(np.sqrt(max_pixels)))
    bw = min(w, max_pixels // bh)

    def starts(n, b):
        return sorted(set(np.linspace(0, n - b, max(1, 2 * (-(-n // b)) - 1)).round().astype(int)),
                      key=lambda s0: abs(s0 - (n - b) / 2))

    best = None
    for r0 in starts(h, bh):
        for c0 in starts(w, bw):
            r, c = op.rows - r0, op.cols - c0
            inside = (r >= -0.5) & (r < bh - 0.5) & (c >= -0.5) & (c < bw - 0.5)
            score = int(inside.sum()) - 1e-9 * (abs(r0 - (h - bh) / 2) + abs(c0 - (w - bw) / 2))
            if best is None or score > best[0]:
                best = (score, r, c, inside)
    _, r, c, keep = best
    if keep.sum() < 8:
        raise InputError(f"gmrf needs at least 8 samples in its {bh} x {bw} px fitting window, "
                         f"got {int(keep.sum())}: give range_px and smoothing")
    mr = margin if bh < h else 0
    mc = margin if bw < w else 0
    return sample_operator(y[keep], r[keep] + mr, c[keep] + mc, (bh + 2 * mr, bw + 2 * mc),
                           op.operator)


_DISSECTIONS = {}


def _dissection(h, w, leaf=64):
    """A nested-dissection order of the ``h x w`` pixels (row-major indices): each block split
    across its longer side by a separator two pixels wide (the 13-point stencil of
    ``(κ² + Δ)²`` reaches two pixels), the two halves first, the separator last; blocks of at
    most ``leaf`` pixels in row-major order. Cached per shape."""
    key = (h, w, leaf)
    if key in _DISSECTIONS:
        return _DISSECTIONS[key]
    out = []

    def block(r0, r1, c0, c1):
        ii, jj = np.mgrid[r0:r1, c0:c1]
        out.append((ii * w + jj).ravel())

    def split(r0, r1, c0, c1):
        hh, ww = r1 - r0, c1 - c0
        if hh * ww <= leaf or min(hh, ww) <= 4:
            block(r0, r1, c0, c1)
        elif hh >= ww:
            m = r0 + hh // 2 - 1
            split(r0, m, c0, c1)
            split(m + 2, r1, c0, c1)
            block(m, m + 2, c0, c1)
        else:
            m = c0 + ww // 2 - 1
            split(r0, r1, c0, m)
            split(r0, r1, m + 2, c1)
            block(r0, r1, m, m + 2)

    split(0, h, 0, w)
    _DISSECTIONS[key] = np.concatenate(out)
    return _DISSECTIONS[key]


_BLAS = []


@contextlib.contextmanager
def _one_blas_thread():
    """Run the block with the BLAS libraries loaded (scipy's and numpy's) on one thread; yields
    whether there was one to limit.

    The banded Cholesky is a stream of small BLAS-3 calls (and the multigrid's coarsest
    grid one dense Cholesky); threaded on a shared two-core machine each waited for the
    other thread (the 512² fit took 20-80 s instead of 0.3 s, the 20² Cholesky 0.35 s
    instead of 1 ms). threadpoolctl finds and limits whichever BLAS is loaded (OpenBLAS, MKL,
    BLIS). Without one the likelihood uses the sparse LU instead.
    """
    if not _BLAS:
        _BLAS.append(ThreadpoolController().select(user_api="blas"))
    blas = _BLAS[0]
    if not blas.lib_controllers:
        yield False
        return
    with blas.limit(limits=1):
        yield True


def _band_order(h, w):
    """Row-major pixel indices of an ``h x w`` grid taken row by row along its shorter side
    (column by column when ``w > h``): the order that keeps ``(κ² + Δ)²`` within
    ``2 min(h, w)`` of the diagonal."""
    idx = np.arange(h * w).reshape(h, w)
    return (idx.T if w > h else idx).reshape(-1)


def _upper_band(mat, h, w):
    """The upper triangle of the symmetric ``mat`` (``h w x h w``, row-major pixels) in the
    order of :func:`_band_order`, in LAPACK's upper band storage (``2 min(h, w) + 1`` rows).

    Examples
    --------
    >>> m = _laplacian2_matrix(3, 4, 0.5)
    >>> ab = _upper_band(m, 3, 4)
    >>> ab.shape, bool(np.allclose(ab[-1], m.diagonal()[_band_order(3, 4)]))
    ((7, 12), True)
    """
    kd = 2 * min(h, w)
    order = _band_order(h, w)
    u = sparse.triu(mat.tocsr()[order][:, order]).tocoo()
    if u.nnz and int(np.max(u.col - u.row)) > kd:       # pragma: no cover
        raise AssertionError("the stencil reaches beyond two rows")
    ab = np.zeros((kd + 1, h * w))
    ab[kd + u.row - u.col, u.col] = u.data
    return ab


def _neg_loglik(op_w, kappa, lam, sigma2=None, cache=None):
    """Profile ``-2 log L + const`` of the samples of ``op_w`` (σ_n² maximised out, or the
    given ``sigma2``), exact.

    ``K = A^T A + λ Q̃`` (``Q̃ = (κ² + Δ_N)²``) by a banded Cholesky factor (LAPACK
    ``pbtrf``; pixels row by row along the window's shorter side, so the 13-point stencil of
    ``Q̃`` lies within ``2 min(h, w)`` of the diagonal: 0.024 s at 96² against SuperLU's
    0.062 s, the same log-determinant to 14 digits), or, if that factorisation fails
    (``K`` not numerically positive definite), a sparse LU (SuperLU, diagonal pivots, in the
    nested-dissection order of :func:`_dissection`: 0.09 s at 96² against COLAMD's 0.17 s;
    SuperLU's symmetric minimum degree took minutes on a bilinear 128² problem):
    ``log det C = log det K - log det(λ Q̃)``, the second from the DCT eigenvalues of
    ``Δ_N``; ``y^T C^{-1} y = y^T (y - A μ)``. Returns ``(value, σ̂²)``.

    ``cache``, a dict kept by the caller for one ``op_w``, holds ``A^T A`` and, per ``κ``,
    ``Q̃`` and ``log det Q̃`` (a search evaluates each ``κ`` at several ``λ``), sparse and
    in LAPACK's band storage: each evaluation is then one sum and the factorisation.
    """
    hc, wc = op_w.shape
    cache = {} if cache is None else cache
    if "data" not in cache:
        cache["data"] = _stencil_matrix(*_data_stencil(op_w)).tocsr()
        cache["data_band"] = _upper_band(cache["data"], hc, wc)
    if ("q", kappa) not in cache:
        q = _laplacian2_matrix(hc, wc, kappa ** 2)
        cache[("q", kappa)] = (q, _upper_band(q, hc, wc), 2.0 * float(
            np.sum(np.log(kappa ** 2 + laplacian_eigenvalues((hc, wc))))))
    q, q_band, logdet_q1 = cache[("q", kappa)]
    logdet_q = hc * wc * np.log(lam) + logdet_q1
    y = op_w.values
    b = np.asarray(op_w.adjoint(y), np.float64).reshape(-1)
    mu = np.empty(hc * wc)
    order = _band_order(hc, wc)
    try:
        with _one_blas_thread() as one:
            if not one:
                raise linalg.LinAlgError("no single-threaded BLAS")
            cb = linalg.cholesky_banded(cache["data_band"] + lam * q_band, overwrite_ab=True,
                                        lower=False, check_finite=False)
            logdet_k = 2.0 * float(np.sum(np.log(cb[-1])))
            mu[order] = linalg.cho_solve_banded((cb, False), b[order], check_finite=False)
    except linalg.LinAlgError:
        perm = _dissection(hc, wc)
        k = (cache["data"] + lam * q)[perm][:, perm]
        lu = splu(k.tocsc(), permc_spec="NATURAL", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
        logdet_k = float(np.sum(np.log(np.abs(lu.U.diagonal()))))
        mu[perm] = lu.solve(b[perm])
    n = op_w.n
    quad = float(np.dot(y, y - op_w.forward(mu)))
    if sigma2 is not None:
        return n * np.log(sigma2) + logdet_k - logdet_q + quad / sigma2, sigma2
    s2 = quad / n
    return n * np.log(max(s2, 1e-300)) + logdet_k - logdet_q, s2


def _fit_hyper(op, y, spacing, range_px, smoothing, sigma2=None):
    """``(range_px, smoothing, info)`` maximising the window's marginal likelihood."""
    op_w = _window(op, y, ML_PIXELS, ML_MARGIN_PX)
    d_w = op.n / (op.shape[0] * op.shape[1])
    table, cache = {}, {}

    def nll(rho, s):
        key = (round(float(rho), 9), float(s))
        if key not in table:
            table[key] = float(_neg_loglik(op_w, range_to_kappa(rho), s * d_w, sigma2,
                                                  cache)[0])
        return table[key]

    fixed_rho, fixed_s = range_px is not None, smoothing is not None
    s = smoothing if fixed_s else SMOOTHING
    rho = range_px
    if not fixed_rho:
        grid = [spacing * g for g in RANGE_STEPS]
        rho = _descend(grid, lambda r: nll(r, s), RANGE_STEPS.index(4.0))
    if not fixed_s:
        s = _descend(SMOOTHINGS, lambda v: nll(rho, v),
                     int(np.argmin(np.abs(np.log(np.asarray(SMOOTHINGS) / s)))))
    if not fixed_rho:
        rho = min([rho / np.sqrt(2.0), rho, rho * np.sqrt(2.0)], key=lambda r: nll(r, s))
    if not fixed_s:
        s = min([s / np.sqrt(10.0), s, s * np.sqrt(10.0)], key=lambda v: nll(rho, v))
    rows = [{"range_px": k[0], "smoothing": k[1], "neg2_loglik": v} for k, v in table.items()]
    return float(rho), float(s), {"window": list(op_w.shape), "n_window": int(op_w.n),
                                  "table": rows}


def _descend(grid, f, start):
    """The grid point where a walk downhill from ``grid[start]`` stops: to the right while
    the next point is strictly lower, else to the left while it is. On a profile unimodal
    along the grid this is the grid's minimum, in 3-4 evaluations of ``f`` instead of
    ``len(grid)``; with a second dip beyond a rise the walk stops in the nearer one.

    Examples
    --------
    >>> calls = []
    >>> f = lambda x: calls.append(x) or (x - 3.2) ** 2
    >>> _descend([1, 2, 3, 4, 5, 6], f, 1), sorted(calls)
    (3, [2, 3, 4])
    """
    seen = {}

    def val(j):
        if j not in seen:
            seen[j] = f(grid[j])
        return seen[j]

    i = start
    for step in (1, -1):
        while 0 <= i + step < len(grid) and val(i + step) < val(i):
            i += step
        if i != start:
            break
    return grid[i]
