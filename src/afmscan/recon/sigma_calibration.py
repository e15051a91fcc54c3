"""Calibrating a per-pixel uncertainty map on the samples themselves (issue 27).

The GMRF's posterior std (:mod:`.gmrf`) is exact for its own prior, but real maps are not
draws of a stationary Gaussian field: on the benchmark's maps it covered 0.50-0.90 of the true
errors within ±1σ and 0.76-0.99 within ±2σ (too wide on smooth maps, too narrow on maps with
steps, whose errors are heavy-tailed and gather where the image is steep). At run time there
is no truth, so the calibration comes from held-out samples:

1. Every :data:`CALIBRATION_EVERY`-th whole path (:func:`holdout_split`: runs of samples along
   a row, :func:`.auto.sample_groups`; every 5th sample for point data) is held out and the
   method refitted on the rest (``refit``: for the GMRF its mean alone with the fitted range
   and smoothing, one solve), giving residuals ``r_i`` at the held-out samples.
2. Their std under the model: ``s_i`` is the full fit's σ at the held-out sample's distance
   ``d_i`` to the nearest remaining sample (σ² averaged over the pixels at that distance from
   a sample in the full fit, interpolated: the refit's own std would take as many draws
   again), and a slope term ``q_i = |∇x̂| d_i`` (the refit's gradient there times the gap:
   where the image is steep, an edge may lie anywhere in the gap), so the variance is
   ``v_i = k² (s_i² + t q_i² + σ_n²)`` (the fitted noise ``σ_n`` scaled with the rest: in the
   GMRF the whole posterior scales with it, and on a real map it is mostly the texture the
   prior does not resolve, which an unsampled pixel has as much as a held-out sample).
3. The held-out samples are weighted so that their distances ``d_i`` have the distribution of
   the unsampled pixels' distances to the nearest sample (a held-out path leaves a wider gap
   than the unsampled pixels have; weights capped at :data:`WEIGHT_CAP`), ``t`` (on the grid
   :data:`SLOPE_WEIGHTS`) and ``k`` maximise their weighted Gaussian likelihood.
4. Heavy tails: a last factor ``c`` (:func:`coverage_scale`) puts the weighted fractions of
   ``|r_i| / √v_i`` within ±c and ±2c as near the middles of issue 27's bands (0.68 of
   0.60-0.76, 0.94 of 0.90-0.98, distances in half-widths) as one factor can.

The calibrated map is the *predictive* std ``σ'(x) = c k √(σ(x)² + t (|∇x̂(x)| d(x))² + σ_n²)``,
``d`` the distance to the nearest sample (0 at a sample, where σ' is ``c k √(σ² + σ_n²)``): the
spread of a new measurement at ``x`` about the reconstruction. Against a noise-free truth it
is too wide by the noise; on the benchmark's maps (exact samples of a measured map) the
fitted ``σ_n`` is the map's own unresolved texture, which the truth has too (without it,
PMN-PT's 20 % random case had its σ shrunk to 0.1x by a noise larger than the held-out
errors).

Chosen on the calibration maps only (``bench.recon_images.CALIBRATION``; 256², μ-paths and
random, 10/15/20 %, the bench's seeds 0-4: 120 cases; ``research/recon27/sigma_rule_check.py``),
counting the cases whose unsampled pixels lie in both of issue 27's bands and the mean miss
``max(|f₁ - 0.68| / 0.08, |f₂ - 0.94| / 0.04)``:

* the hold-out, :data:`CALIBRATION_EVERY`: every 8th path (the check's :data:`HOLDOUT_EVERY`,
  stop 34's rule) 102 of 120, mean miss 0.74, worst 2.88; every 6th 100, 0.73; every 5th
  **108, 0.65, worst 1.69**; every 4th 105, 0.69; every 3rd (seeds 0-2 only) 63 of 72
  against 64. At 10 % μ-paths on 256² every 8th path holds out about 33 paths, whose
  correlated residuals left the scale uncertain by 10-15 % (the factor the truth needed was
  0.8-1.4 on PTO); every 5th holds out 1.6x as many for the same one refit, while its wider
  gaps are still mended by the distance weights (step 3). Two or four disjoint every-8th
  hold-outs pooled (:data:`HOLDOUT_FOLDS`) did as well (seeds 0-2: 62 and 65 of 72) but cost
  a refit each (0.2 s at 512²).
* the slope weight's cap :data:`SLOPE_WEIGHT_MAX`: 40 and 1000 gave the same (108 of 120),
  4 gave 105 with every 5th path; 40 is kept. (The cap of 4 was set when the noise was not yet
  scaled with the rest, and the uncapped grid then put nearly all the variance on the slope
  term in two cases.)
* tried and not kept, no better on these maps, every 8th path held out. At seed 0 (24 cases,
  22 for the rule): the slope term from the gradient smoothed over 2, 4, 8 px (21, 19, 16) or
  its maximum over 5, 9 px (21, 19), the curvature instead of the slope (18), σ's growth with
  the distance to the data fitted as a power (22). At seeds 0-2 (72 cases, 64 and mean miss
  0.72 for the rule): a separate weight of the noise (64, 0.72), a power of σ fitted to match
  both held-out fractions (61), per-distance-bin factors (63), a local scale interpolated from
  the held-out residuals (63-64), σ smoothed against its Monte-Carlo noise (63), a constant
  factor x1.03 on μ-paths (61), and other centres than 0.68 / 0.94 (58-64).
"""

from __future__ import annotations

import time

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from .auto import MIN_GROUP, sample_groups
from .offgrid import sample_operator

__all__ = ["calibrate_sigma", "holdout_split", "coverage_scale", "HOLDOUT_EVERY", "CALIBRATION_EVERY", "HOLDOUT_FOLDS",
           "SLOPE_WEIGHTS",
           "SLOPE_WEIGHT_MAX", "WEIGHT_CAP", "REFIT_TOL", "MIN_HELD", "DISTANCE_EDGES_PX", "TARGET_CENTRES"]

#: Every this-many-th whole path (or sample, for point data) is held out to *check* a σ
#: (:func:`.uncertainty.holdout_calibration`, issue 27's hardware protocol).
HOLDOUT_EVERY = 8

#: Every this-many-th whole path (or sample) is held out to *calibrate* σ (:func:`calibrate_sigma`):
#: more held-out paths than :data:`HOLDOUT_EVERY` gives, for the same one refit (see the module
#: docstring).
CALIBRATION_EVERY = 5

#: Disjoint hold-outs pooled (each a refit).
HOLDOUT_FOLDS = 1

#: Largest slope weight ``t`` tried (chosen on the calibration maps, see the module docstring).
SLOPE_WEIGHT_MAX = 40.0

#: The slope weights ``t`` tried: 0 and a factor 10^0.2 apart from 1e-4 up to :data:`SLOPE_WEIGHT_MAX`.
SLOPE_WEIGHTS = (0.0,) + tuple(float(v) for v in 10.0 ** np.arange(-4.0, np.log10(SLOPE_WEIGHT_MAX) + 1e-9, 0.2))

#: Cap of the distance weights of the held-out samples (relative to the mean weight 1 before
#: normalising).
WEIGHT_CAP = 10.0

#: Relative tolerance of a refit's solve. The held-out residuals of a smooth map are small (PTO,
#: 10 % random pixels, 47.7 dB): at 1e-4 the refit's error was part of them (the calibrated
#: ±1σ fraction 0.803 against 0.717 at the mean's 1e-7); 1e-6 gave 0.718 in 17 iterations
#: instead of 22.
REFIT_TOL = 1e-6

#: Fewer held-out samples than this leave σ uncalibrated.
MIN_HELD = 32

#: Bin edges (px) of the distance to the nearest sample, for σ's shape and the weights.
DISTANCE_EDGES_PX = (0.0, 0.5, 1.2, 1.7, 2.2, 2.7, 3.5, 4.5, 5.5, 7.0, 9.0, 12.0, 16.0, 22.0, 30.0, 45.0,
                     64.0, np.inf)

#: Fractions within ±1σ and ±2σ aimed at, and the half-widths of issue 27's bands about them.
TARGET_CENTRES = ((0.68, 0.08), (0.94, 0.04))


def holdout_split(rows, cols, every=HOLDOUT_EVERY, offset=None):
    """Which samples to hold out: every ``every``-th whole path, or every ``every``-th sample.

    Paths are runs along a row (:func:`.auto.sample_groups`); the data count as paths when
    runs of at least :data:`.auto.MIN_GROUP` samples hold half of them and there are at least
    ``2 every`` runs. The paths (samples) ``offset, offset + every, ...`` are held out (default
    ``offset = every - 1``).

    Returns
    -------
    held : ndarray of bool
    kind : {"paths", "points"}
    n_groups : int
        Paths (or samples) there were to choose from.

    Examples
    --------
    >>> import numpy as np
    >>> rows = np.repeat(np.arange(32) * 3.0, 10); cols = np.tile(np.arange(10.0), 32)
    >>> held, kind, n = holdout_split(rows, cols)
    >>> kind, n, int(held.sum())
    ('paths', 32, 40)
    """
    offset = every - 1 if offset is None else int(offset)
    g = sample_groups(rows, cols)
    sizes = np.bincount(g)
    n = g.size
    if float(np.sum(sizes[sizes >= MIN_GROUP])) >= 0.5 * n and sizes.size >= 2 * every:
        return g % every == offset, "paths", int(sizes.size)
    return np.arange(n) % every == offset, "points", int(n)


def coverage_scale(ratio, weights=None):
    """The factor ``c`` that puts the (weighted) fractions of ``ratio <= c`` and ``ratio <= 2c``
    nearest the middles of issue 27's bands, :data:`TARGET_CENTRES`, in half-widths (the
    larger of the two distances minimised).

    Parameters
    ----------
    ratio : array_like
        ``|error| / σ`` per sample, >= 0.
    weights : array_like, optional
        Per-sample weights (default equal).

    Examples
    --------
    >>> import numpy as np
    >>> r = np.abs(np.random.default_rng(0).normal(scale=2.0, size=20000))
    >>> c = coverage_scale(r)                 # Gaussian: 0.683 / 0.954 at c = 2
    >>> round(c, 2), round(float(np.mean(r <= c)), 2), round(float(np.mean(r <= 2 * c)), 2)
    (1.92, 0.66, 0.95)
    """
    a = np.asarray(ratio, np.float64)
    w = np.ones_like(a) if weights is None else np.asarray(weights, np.float64)
    order = np.argsort(a)
    a, w = a[order], w[order]
    cdf = np.cumsum(w) / np.sum(w)
    cs = np.exp(np.linspace(np.log(1e-2), np.log(1e2), 1201))

    def frac(x):
        i = np.searchsorted(a, x, side="right")
        return np.where(i > 0, cdf[np.maximum(i - 1, 0)], 0.0)

    (m1, h1), (m2, h2) = TARGET_CENTRES
    miss = np.maximum(np.abs(frac(cs) - m1) / h1, np.abs(frac(2 * cs) - m2) / h2)
    return float(cs[int(np.argmin(miss))])


def _pixels(rows, cols, shape):
    """Each position's nearest pixel, ``(n, 2)`` integers."""
    return np.column_stack([np.clip(np.rint(rows), 0, shape[0] - 1),
                            np.clip(np.rint(cols), 0, shape[1] - 1)]).astype(np.int64)


def _nearest_mask(rows, cols, shape):
    m = np.zeros(shape, bool)
    p = _pixels(rows, cols, shape)
    m[p[:, 0], p[:, 1]] = True
    return m


def _fit_variance(r, s2, q2, sn2, w):
    """``(t, k²)`` of the weighted Gaussian likelihood of ``r ~ N(0, k² (s² + t q² + σ_n²))``,
    ``t`` on :data:`SLOPE_WEIGHTS`, ``k²`` in closed form per ``t``."""
    ts = np.asarray(SLOPE_WEIGHTS)[:, None]
    v = np.maximum(s2[None, :] + ts * q2[None, :] + sn2, 1e-300)
    k2 = np.maximum(np.sum(w * r * r / v, axis=1, keepdims=True) / np.sum(w), 1e-300)
    nll = np.sum(w * np.log(k2 * v), axis=1)
    i = int(np.argmin(nll))
    return float(ts[i, 0]), float(k2[i, 0])


def _weighted_cov(ratio, w):
    w = w / np.sum(w)
    return {"within_1sigma": float(np.sum(w * (ratio <= 1.0))), "within_2sigma": float(np.sum(w * (ratio <= 2.0)))}


def calibrate_sigma(values, rows, cols, shape, image, std, refit, *, sigma_n_m=0.0, every=CALIBRATION_EVERY,
                    folds=None, operator="bilinear"):
    """Rescale a per-pixel std by held-out samples, with a slope term (see the module docstring).

    Parameters
    ----------
    values, rows, cols, shape
        The samples, as :func:`afmscan.recon.api.reconstruct`.
    image, std : ndarray, shape ``shape``
        The reconstruction from all the samples and the std to calibrate (its shape in space:
        the GMRF posterior std), metres.
    refit : callable
        ``refit(values, rows, cols)`` -> the same method's image from a subset of the samples.
    sigma_n_m : float
        The measurement noise's std (the held-out samples carry it on top of the image's error).
    every : int
        Hold out every ``every``-th path or sample.
    folds : int, optional
        How many such hold-outs (disjoint, ``every / folds`` paths apart; each one refit);
        default :data:`HOLDOUT_FOLDS`.
    operator : {"bilinear", "nearest"}
        How the images are read at the held-out positions.

    Returns
    -------
    sigma : ndarray of float64, shape ``shape``
        The calibrated predictive std, metres (``std`` unchanged when too few samples can be
        held out).
    info : dict
        ``applied``; then ``kind``, ``every``, ``n_held``, ``k``, ``slope_weight`` (``t``), ``c``,
        ``scale`` (``c k``), ``heldout_before`` and ``heldout_after`` (weighted fractions of the
        held-out residuals within ±1σ, ±2σ of the predictive std, before and after), ``time_s``;
        or ``why``.

    Examples
    --------
    >>> import numpy as np
    >>> from afmscan.recon.gmrf import gmrf, range_to_kappa, sample_prior
    >>> z = sample_prior((64, 64), range_to_kappa(12.0), 1.0, seed=0)
    >>> m = np.random.default_rng(0).random(z.shape) < 0.2
    >>> r, c = np.nonzero(m)
    >>> x, info = gmrf(z[m], r, c, z.shape, return_info=True)
    >>> fit = dict(range_px=info["range_px"], smoothing=info["smoothing"], n_samples=0)
    >>> sd, cal = calibrate_sigma(z[m], r, c, z.shape, x, info["uncertainty_m"],
    ...                           lambda v, rr, cc: gmrf(v, rr, cc, z.shape, **fit))
    >>> cal["applied"], cal["kind"], sd.shape
    (True, 'points', (64, 64))
    """
    t0 = time.perf_counter()
    folds = HOLDOUT_FOLDS if folds is None else folds
    v = np.asarray(values, np.float64)
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    shape = tuple(int(n) for n in shape)
    std = np.asarray(std, np.float64)
    # distances to the nearest sample of all of them (the map's pixels)
    full = _nearest_mask(r, c, shape)
    d_full = ndimage.distance_transform_edt(~full)
    edges = np.asarray(DISTANCE_EDGES_PX)
    nb = edges.size - 1
    b_full = np.clip(np.digitize(d_full.ravel(), edges) - 1, 0, nb - 1)
    cnt = np.bincount(b_full, minlength=nb)
    ok = cnt > 0
    d_mean = np.bincount(b_full, d_full.ravel(), minlength=nb)[ok] / cnt[ok]
    s2_mean = np.bincount(b_full, std.ravel() ** 2, minlength=nb)[ok] / cnt[ok]
    p_free = np.bincount(b_full[~full.ravel()], minlength=nb) / max(int((~full).sum()), 1)
    parts, n_held = [], 0
    for j in range(int(folds)):
        held, kind, n_groups = holdout_split(r, c, every, every - 1 - j * (every // max(int(folds), 1)))
        if held.sum() < MIN_HELD or (~held).sum() < 8:
            return std, {"applied": False, "why": f"too few samples to hold every {every}th {kind[:-1]} out "
                                                  f"({int(held.sum())} held out, at least {MIN_HELD} needed)"}
        n_held += int(held.sum())
        img_t = np.asarray(refit(v[~held], r[~held], c[~held]), np.float64)
        test = sample_operator(v[held], r[held], c[held], shape, operator)
        res_j = test.values - test.forward(img_t)
        # the held-out samples' distances to the nearest remaining sample
        d_held = cKDTree(_pixels(r[~held], c[~held], shape)).query(_pixels(test.rows, test.cols, shape))[0]
        s2_j = np.interp(d_held, d_mean, s2_mean)
        q2_j = (test.forward(np.hypot(*np.gradient(img_t))) * d_held) ** 2
        # weights: the held-out distances distributed as the unsampled pixels' are
        b_held = np.clip(np.digitize(d_held, edges) - 1, 0, nb - 1)
        p_held = np.bincount(b_held, minlength=nb) / b_held.size
        w_j = np.minimum(p_free[b_held] / np.maximum(p_held[b_held], 1e-300), WEIGHT_CAP)
        parts.append((res_j, s2_j, q2_j, w_j if np.any(w_j > 0) else np.ones_like(w_j)))
    res, s2, q2, w = (np.concatenate(a) for a in zip(*parts))
    sn2 = float(sigma_n_m) ** 2
    t, k2 = _fit_variance(res, s2, q2, sn2, w)
    pred = np.sqrt(k2 * (s2 + t * q2 + sn2))
    cscale = coverage_scale(np.abs(res) / np.maximum(pred, 1e-300), w)
    q_map2 = (np.hypot(*np.gradient(np.asarray(image, np.float64))) * d_full) ** 2
    sigma = cscale * np.sqrt(k2 * (std ** 2 + t * q_map2 + sn2))
    before = _weighted_cov(np.abs(res) / np.maximum(np.sqrt(s2 + sn2), 1e-300), w)
    after = _weighted_cov(np.abs(res) / np.maximum(cscale * pred, 1e-300), w)
    return sigma, {"applied": True, "kind": kind, "every": int(every), "n_groups": n_groups,
                   "folds": int(folds), "n_held": n_held, "k": float(np.sqrt(k2)), "slope_weight": t, "c": cscale,
                   "scale": float(cscale * np.sqrt(k2)), "heldout_before": before, "heldout_after": after,
                   "time_s": time.perf_counter() - t0}
