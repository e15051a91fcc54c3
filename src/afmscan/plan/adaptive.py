"""Adaptive μ-paths: the next μ-paths chosen from what has been measured so far.

The scan runs in rounds (:func:`round_schedule`). The first share of the budget is a
spread-out plan chosen before anything is measured; after that, each round's μ-paths are
chosen by :func:`select_mupaths` from an estimate of the image (made by the caller, e.g.
:mod:`afmscan.sim.adaptive_scan`, from the samples so far) and the mask of the pixels already
measured or planned. Everything here is plain numpy on arrays: no reconstruction, no stage.

The selection rule: an expected reduction in distortion per second
------------------------------------------------------------------
For every pixel ``p`` let ``d(p)`` be its distance (pixels) to the nearest measured or planned
pixel and ``a(p)`` the local *activity* of the current estimate ``x̂``: its gradient
magnitude at scale ``σ`` (Gaussian derivative), over its mean, plus a floor ``a₀``
(:func:`activity_map`). An interpolating reconstruction errs by about
``|∇x| · d`` at ``p`` (first-order Taylor from the nearest sample), and a new sample at ``p``
removes that error over a neighbourhood whose size grows with ``d`` (the pixels now closer to
it than to any other sample). So a pixel's *information* is ::

    I(p) = a(p) · d(p)^α          (α = 2 by default: error amplitude x area, per unit a)

the expected reduction in distortion (ERD) of SLADS [1]_ with its trained regression replaced by
this a-priori error model. A candidate μ-path (``length_px`` pixels along a row, on no pixel
already measured or planned; paths may touch end to end) is worth the sum of ``I`` over its
pixels, and costs the time it takes: the fixed per-target time (engage, pre-scan, scan, tip-up)
plus the move to it, from the nearest of the stage's position and the ends of the μ-paths
already chosen in this round (the route the ordering will then find; travel-aware selection
as in FAST [2]_). The rule picks, greedily, the candidate of the largest information per second,
marks it planned (which lowers ``d`` around it, so the next pick goes elsewhere: the batch
spreads out by itself), and repeats until the round's count is reached. With a flat activity
(nothing measured yet) the same rule gives a spread-out, space-filling first round.

The rule ``std_slope``: posterior std x local slope per second (issue 27)
------------------------------------------------------------------------
Once data exist (``rule="std_slope"``; the default stays ``erd``, :data:`DEFAULT_RULE`), the
distance's amplitude is replaced by the reconstruction's own uncertainty: the intermediate estimate is the GMRF posterior
(:func:`afmscan.recon.gmrf.gmrf`), which gives a per-pixel posterior standard deviation
``σ(p)``, and a pixel's information is ::

    I(p) = a(p) · σ(p)^β · d(p)^γ     (β = 1, γ = 1: std x slope x the size of the area a new sample takes over)

``a`` the same activity (the local slope, normalised, plus the floor). Within a round the
chosen μ-paths are not measured yet, so ``σ`` is carried through the greedy batch by a
calibrated proxy: ``g(d)``, the median of the GMRF std over the pixels at distance ``d`` from
the data it was computed from (:func:`std_profile`, made non-decreasing), and
``σ_eff(p) = σ(p) · g(d_now(p)) / g(d_data(p))`` where ``d_now`` counts the μ-paths already
planned (in the previous round when pipelined, and in this round so far). The cost per second
is the same travel-aware one. Before any data (the a-priori rounds) both rules are the same
space-filling ``d^α``.

Is the activity evidence? A held-out test (issue 27)
---------------------------------------------------
On a nearly featureless, noisy specimen the estimate's slope is where the samples happen to be
(an interpolant is rough at its data and smooth between them), not where the specimen's features
are, and the rule then clumps the next μ-paths near the old ones. So before a round is chosen
from data, :func:`activity_test` asks whether the activity predicts data it has not seen: the
samples are split into two halves by μ-path (even and odd visit index), each half is estimated
alone, and the activity of each half's estimate at the other half's samples is correlated with
the slope measured along those μ-paths (:func:`path_slope`, at the activity's scale). If the
mean correlation is not above ``z`` standard errors (one-sided, ``z = 2``; the error from the
number of independent stretches of the held-out μ-paths), the activity is not distinguishable
from noise and the round falls back to the a-priori, spread-out allocation (``d^α``, every rule)
as if no data existed yet. ``AdaptiveConfig(activity_test=False)`` turns the test off.

Defaults (``α = 2``, ``a₀ = 0.5``, ``σ = 2`` px, first round 40 % of the budget, rounds of
15 %) were set on the calibration maps of :mod:`afmscan.bench.adaptive_bench`; see
docs/adaptive.md.

References
----------
.. [1] G. M. D. P. Godaliyadda, D. H. Ye, M. D. Uchic, M. A. Groeber, G. T. Buzzard and
   C. A. Bouman, "A framework for dynamic image sampling based on supervised learning",
   IEEE Trans. Computational Imaging 4(1), 1-16, 2018 (SLADS).
.. [2] S. Kandel, T. Zhou, A. V. Babu, Z. Di, X. Li, X. Ma, M. Holt, A. Miceli, C. Phatak and
   M. J. Cherukara, "Demonstration of an AI-driven workflow for autonomous high-resolution
   scanning microscopy", Nature Communications 14, 5501, 2023 (FAST).
.. [3] Y. Zhang, G. M. D. P. Godaliyadda, N. Ferrier, E. B. Gulsoy, C. A. Bouman and
   C. Phatak, "SLADS-Net: supervised learning approach for dynamic sampling using deep neural
   networks", Ultramicroscopy 193, 2018.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

from .._shared.errors import InputError
from .grid import ScanPlan, check_plan_geometry
from .ordering import ORDERINGS, order_targets, travel_m
from .._shared.validate import check_fraction, check_int, check_shape

__all__ = ["AdaptiveConfig", "DEFAULT_FIRST_ROUND", "DEFAULT_ROUND_SIZE", "round_schedule", "activity_map",
           "information_map", "select_mupaths", "std_profile", "RULES", "DEFAULT_RULE", "order_round", "plan_adaptive", "adaptive_budget", "round_seed",
           "ESTIMATE_METHODS", "adaptive_config",
           "path_slope", "activity_test", "split_halves"]

#: Share of the μ-path budget spent on the spread-out first round (before anything is measured).
DEFAULT_FIRST_ROUND = 0.4
#: Share of the μ-path budget chosen per adaptive round.
DEFAULT_ROUND_SIZE = 0.15
#: Fast reconstructions the intermediate estimates may use (names of afmscan.recon methods).
ESTIMATE_METHODS = ("gmrf", "tps", "wbp", "linear")
#: Selection rules once data exist: ``std_slope`` (posterior std x slope, needs ``gmrf``) or
#: ``erd`` (slope x distance^alpha, any estimate).
RULES = ("std_slope", "erd")
#: The rule when none is given: ``erd``. ``std_slope`` ties it on the calibration maps (512², mean
#: gain over the fixed plan at 5 / 10 %: +8.54 / +7.38 dB against +8.61 / +7.39, SSIM lower at 5 %),
#: costs about twice the CPU per round, and is not better on the reported maps (docs/adaptive.md).
DEFAULT_RULE = "erd"
#: The estimate of each rule when none is given.
DEFAULT_ESTIMATE = {"std_slope": "gmrf", "erd": "tps"}


@dataclass(frozen=True)
class AdaptiveConfig:
    """Options of an adaptive μ-path scan (see the module docstring; library defaults)."""

    #: Share of the budget's μ-paths in the spread-out first round, in (0, 1] (1: not adaptive).
    first_round: float = DEFAULT_FIRST_ROUND
    #: Share of the budget's μ-paths chosen per adaptive round, in (0, 1].
    round_size: float = DEFAULT_ROUND_SIZE
    #: Choose round k+1 while round k is scanned, from the data of rounds up to k-1 (round k's
    #: positions count as planned): the computing then overlaps the motion. False: the stage
    #: waits for each round's choice, from all data so far, and the wait is added to the time.
    pipelined: bool = True
    #: Exponent of the distance to the nearest sample in the information ``a d^alpha``.
    alpha: float = 2.0
    #: Floor added to the normalised activity (keeps flat regions covered).
    activity_floor: float = 0.5
    #: Scale (pixels) of the Gaussian derivative that measures the estimate's activity.
    activity_sigma_px: float = 2.0
    #: Weight of the move time in a candidate's cost (0: travel ignored).
    travel_weight: float = 1.0
    #: Selection rule once data exist (:data:`RULES`; module docstring).
    rule: str = DEFAULT_RULE
    #: Exponent ``β`` of the posterior std in ``a σ^β d^γ`` (rule ``std_slope``).
    std_power: float = 1.0
    #: Exponent ``γ`` of the distance (the area a new sample takes over) in ``a σ^β d^γ``.
    std_area_power: float = 1.0
    #: Fast method for the intermediate estimates (the final image uses the library's default);
    #: None: the rule's (:data:`DEFAULT_ESTIMATE`).
    estimate_method: str = None
    #: Method of the estimate whose slope is the activity (one of :data:`ESTIMATE_METHODS`); None:
    #: the intermediate estimate's. With ``std_slope``, ``tps`` takes the slope from the thin plate and
    #: only the std from the GMRF (one more estimate per round).
    slope_method: str = None
    #: Perturbation-optimisation draws of the intermediate GMRF std (relative MC error 1/√(2n)).
    estimate_std_samples: int = 8
    #: The intermediate estimates are computed on a grid this many times coarser.
    estimate_downsample: int = 2
    #: Relative tolerance of the intermediate thin-plate fit (the final image converges to 1e-7).
    estimate_tol: float = 1e-4
    #: Test, before each round chosen from data, whether the activity predicts held-out μ-paths
    #: (:func:`activity_test`); if not, the round is allocated as before any data (spread out).
    activity_test: bool = True
    #: One-sided threshold of that test, in standard errors of the held-out correlation.
    activity_test_z: float = 2.0

    def __post_init__(self):
        for name, opt in (("first_round", "--first-round"), ("round_size", "--round-size")):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and 0 < v <= 1):
                raise InputError(f"{opt} must be a share of the μ-path budget in (0, 1], got {v!r}")
        if self.rule not in RULES:
            raise InputError(f"adaptive rule must be one of {', '.join(RULES)}, got {self.rule!r}")
        for name in ("alpha", "activity_floor", "activity_sigma_px", "travel_weight", "std_power",
                     "std_area_power", "activity_test_z"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise InputError(f"adaptive {name} must be a finite number >= 0, got {v!r}")
        if self.activity_sigma_px <= 0:
            raise InputError(f"adaptive activity_sigma_px must be positive, got {self.activity_sigma_px!r}")
        if self.estimate_method is not None and self.estimate_method not in ESTIMATE_METHODS:
            raise InputError(f"adaptive estimate_method must be one of {', '.join(ESTIMATE_METHODS)}, "
                             f"got {self.estimate_method!r}")
        if self.slope_method is not None and self.slope_method not in ESTIMATE_METHODS:
            raise InputError(f"adaptive slope_method must be one of {', '.join(ESTIMATE_METHODS)}, "
                             f"got {self.slope_method!r}")
        if self.rule == "std_slope" and self.estimator != "gmrf":
            raise InputError(f"adaptive rule std_slope needs the gmrf estimate (the one with a posterior std), "
                             f"got estimate_method {self.estimate_method!r}")
        check_int(self.estimate_std_samples, "adaptive estimate_std_samples", minimum=2)
        check_int(self.estimate_downsample, "adaptive estimate_downsample", minimum=1)
        if not (self.estimate_tol > 0):
            raise InputError(f"adaptive estimate_tol must be positive, got {self.estimate_tol!r}")

    @property
    def estimator(self):
        """The intermediate estimate's method: ``estimate_method`` or the rule's default."""
        return self.estimate_method or DEFAULT_ESTIMATE[self.rule]

    @property
    def slope_estimator(self):
        """The method of the estimate whose slope is the activity: ``slope_method`` or :attr:`estimator`."""
        return self.slope_method or self.estimator

    @property
    def lag(self):
        """Rounds between the data a choice uses and the round it chooses (1 pipelined, 0 not)."""
        return 1 if self.pipelined else 0


def adaptive_config(first_round=None, round_size=None, pipelined=None, rule=None):
    """The :class:`AdaptiveConfig` of the command-line options, ``None`` if none is set.

    Unset options (``None``) keep the library defaults; the shares and the rule are checked
    here, so a bad ``--first-round``, ``--round-size`` or ``--rule`` fails before anything runs.

    Examples
    --------
    >>> adaptive_config() is None
    True
    >>> adaptive_config(rule="std_slope").estimator
    'gmrf'
    """
    given = {k: v for k, v in (("first_round", first_round), ("round_size", round_size),
                               ("pipelined", pipelined), ("rule", rule)) if v is not None}
    return AdaptiveConfig(**given) if given else None


def adaptive_budget(shape, fraction, length_px):
    """Number of μ-paths of ``length_px`` pixels that sample ``fraction`` of ``shape``: the same
    budget as the fixed μ-path plan (:func:`afmscan.plan.patterns.mupaths`)."""
    h, w = check_shape(shape)
    f = check_fraction(fraction)
    L = int(length_px)
    if not (1 <= L <= w):
        raise InputError(f"the μ-path length must be between 1 and the row length {w} px, got {L}")
    n = max(1, int(round(f * h * w / L)))
    per_row = w // L
    if n > per_row * h:
        raise InputError(f"--fraction {f:g} is out of reach for {L} px μ-paths on {h}x{w} "
                         f"(at most {per_row * h * L / (h * w):.3f} without overlap)")
    return n


def round_schedule(n_total, first_round=DEFAULT_FIRST_ROUND, round_size=DEFAULT_ROUND_SIZE, pipelined=True):
    """How many μ-paths each round scans.

    The first ``round(first_round · n_total)`` (at least 1) are the spread-out first round;
    pipelined, it is scanned as two rounds, so that the first choice from data (made from the
    first half while the second is scanned) is ready when the second half ends. The rest comes
    in rounds of ``round(round_size · n_total)`` (at least 1; the last may be smaller).

    Returns
    -------
    list of int
        μ-paths per round, summing to ``n_total``.
    """
    n_total = check_int(n_total, "the μ-path budget", minimum=1)
    AdaptiveConfig(first_round=first_round, round_size=round_size)      # checks both shares
    n1 = min(n_total, max(1, int(round(first_round * n_total))))
    counts = [n1 // 2, n1 - n1 // 2] if (pipelined and n1 >= 2) else [n1]
    per = max(1, int(round(round_size * n_total)))
    left = n_total - n1
    while left > 0:
        k = min(per, left)
        counts.append(k)
        left -= k
    return counts


def activity_map(estimate, sigma_px=2.0, floor=0.5):
    """The local activity ``a = |∇_σ x̂| / mean|∇_σ x̂| + floor`` of an estimate.

    Parameters
    ----------
    estimate : ndarray (rows, cols)
        The current estimate of the image (any unit).
    sigma_px : float
        Scale of the Gaussian derivative, pixels.
    floor : float
        Added everywhere (with 0, flat regions would never be sampled again).

    Returns
    -------
    ndarray (rows, cols)
        Dimensionless, mean ``1 + floor``; all ``1 + floor`` for a flat estimate.
    """
    x = np.asarray(estimate, float)
    if x.ndim != 2 or not np.all(np.isfinite(x)):
        raise InputError("the estimate must be a finite 2-D array")
    g = ndimage.gaussian_gradient_magnitude(x, float(sigma_px), mode="nearest")
    m = float(g.mean())
    a = g / m if m > 0 else np.ones_like(g)
    return a + float(floor)


def split_halves(target):
    """Boolean mask of the first half of a split of samples by μ-path: even visit index.

    Examples
    --------
    >>> split_halves([0, 0, 1, 1, 2]).tolist()
    [True, True, False, False, True]
    """
    return np.asarray(target, np.int64) % 2 == 0


def path_slope(values, cols, target, sigma_px=2.0):
    """The slope magnitude measured along each μ-path, at every sample (units of ``values`` per pixel).

    Within a μ-path (samples of one ``target``, sorted by column), the Gaussian derivative at
    scale ``sigma_px`` of the height profile: the along-path part of the activity, from the data
    alone.

    Returns
    -------
    slope : ndarray
        ``|dz/dcol|`` per sample, in the input's order.
    n_eff : float
        Number of independent stretches (of the smoothed white-noise length ``2 √π σ``) over all
        μ-paths, at least one per μ-path: the sample size of a correlation with ``slope``.

    Examples
    --------
    >>> import numpy as np
    >>> c = np.tile(np.arange(20.0), 2); t = np.repeat([0, 1], 20)
    >>> slope, n_eff = path_slope(np.where(t == 0, 2.0, 0.5) * c, c, t, 2.0)
    >>> np.round(slope[[10, 30]], 2).tolist(), round(float(n_eff), 2)
    ([2.0, 0.5], 5.64)
    """
    v = np.asarray(values, float)
    c = np.asarray(cols, float)
    t = np.asarray(target, np.int64)
    if not (v.shape == c.shape == t.shape) or v.ndim != 1:
        raise InputError("values, cols and target must be 1-D arrays of one length")
    out = np.zeros_like(v)
    n_eff = 0.0
    order = np.lexsort((c, t))
    bounds = np.flatnonzero(np.diff(t[order])) + 1
    for i in np.split(order, bounds):
        if len(i) < 2:
            n_eff += 1.0
            continue
        step = max(float(np.median(np.diff(c[i]))), 1e-6)
        out[i] = np.abs(ndimage.gaussian_filter1d(v[i], float(sigma_px) / step, order=1, mode="nearest")) / step
        n_eff += max(1.0, len(i) * step / (2.0 * np.sqrt(np.pi) * float(sigma_px)))
    return out, n_eff


def activity_test(estimates, values, rows, cols, target, sigma_px=2.0, z=2.0):
    """Does the estimate's activity predict held-out μ-paths? (module docstring)

    Parameters
    ----------
    estimates : (ndarray, ndarray)
        The estimates of the two halves of :func:`split_halves` (first: even visit index).
    values, rows, cols, target : ndarray
        All the samples the two halves were made from (rows, cols in pixels).
    sigma_px : float
        The activity's scale (:func:`activity_map`).
    z : float
        One-sided threshold, in standard errors.

    Returns
    -------
    dict
        ``r`` (mean over both directions of the correlation between one half's activity and the
        slope measured along the other half's μ-paths), ``r_halves`` (the two), ``threshold`` (``z``
        standard errors; None if a half has fewer than 3 samples: not predictive), ``n_eff`` (the
        smaller of the two directions'), ``predictive`` (``r > threshold``).

    Examples
    --------
    >>> import numpy as np
    >>> rows, cols = np.repeat(np.arange(0, 64, 4.0), 64), np.tile(np.arange(64.0), 16)
    >>> target = np.repeat(np.arange(16), 64)
    >>> z = np.where(np.add.outer(np.arange(64), np.arange(64)) % 32 < 16, 0.0, 1.0)   # stripes
    >>> est = np.array([z, z]); v = z[rows.astype(int), cols.astype(int)]
    >>> activity_test(est, v, rows, cols, target)["predictive"]
    True
    >>> noise = np.random.default_rng(0).standard_normal(v.size)
    >>> activity_test(np.random.default_rng(1).standard_normal((2, 64, 64)), noise, rows, cols, target)["predictive"]
    False
    """
    v, r, c = (np.asarray(a, float) for a in (values, rows, cols))
    t = np.asarray(target, np.int64)
    if not (v.shape == r.shape == c.shape == t.shape):
        raise InputError("values, rows, cols and target must have one length")
    first = split_halves(t)
    cors, n_effs = [], []
    for k, held in enumerate((~first, first)):           # half k's estimate, the other half's data
        est = np.asarray(estimates[k], float)
        if held.sum() < 3:
            return {"r": 0.0, "threshold": None, "n_eff": 0.0, "predictive": False}     # too few to test
        g = ndimage.gaussian_gradient_magnitude(est, float(sigma_px), mode="nearest")
        h, w = g.shape
        ga = g[np.clip(np.rint(r[held]).astype(np.int64), 0, h - 1), np.clip(np.rint(c[held]).astype(np.int64), 0, w - 1)]
        slope, n_eff = path_slope(v[held], c[held], t[held], sigma_px)
        ok = ga.std() > 0 and slope.std() > 0
        cors.append(float(np.corrcoef(ga, slope)[0, 1]) if ok else 0.0)
        n_effs.append(n_eff)
    r_mean = float(np.mean(cors))
    threshold = float(z) / np.sqrt(2.0 * min(n_effs))          # every μ-path counts at least once
    return {"r": r_mean, "r_halves": cors, "threshold": threshold, "n_eff": float(min(n_effs)),
            "predictive": bool(r_mean > threshold)}


def _distance(measured):
    """Distance (pixels) from every pixel to the nearest True pixel of ``measured``."""
    h, w = measured.shape
    if not measured.any():
        return np.full((h, w), float(h + w))
    return ndimage.distance_transform_edt(~measured)


def information_map(measured, activity, alpha=2.0):
    """``I = a · d^α``: what measuring each pixel is expected to remove (module docstring)."""
    m = np.asarray(measured, bool)
    return np.asarray(activity, float) * _distance(m) ** float(alpha)


def std_profile(std, distance_px, bin_px=0.5, max_bins=256):
    """The calibrated proxy ``g(d)`` of a posterior std: its median at each distance to the data.

    Parameters
    ----------
    std : ndarray (rows, cols)
        Posterior standard deviation (any unit), computed from some samples.
    distance_px : ndarray (rows, cols)
        Every pixel's distance (pixels) to the nearest of those samples.
    bin_px : float
        Width of the distance bins (widened so that there are at most ``max_bins``).

    Returns
    -------
    d_tab, g_tab : ndarray
        Bin centres (pixels, from 0) and the median std per bin, non-decreasing in ``d`` (empty
        bins take the previous one's value); :func:`numpy.interp` of them is ``g``.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.add.outer(np.arange(4.0), np.zeros(3))
    >>> d_tab, g_tab = std_profile(2.0 * d + 1.0, d, bin_px=1.0)
    >>> d_tab.tolist(), g_tab.tolist()
    ([0.5, 1.5, 2.5, 3.5], [1.0, 3.0, 5.0, 7.0])
    """
    sd = np.asarray(std, float)
    d = np.asarray(distance_px, float)
    if sd.shape != d.shape or sd.ndim != 2 or not (np.all(np.isfinite(sd)) and np.all(np.isfinite(d))):
        raise InputError("std and distance_px must be finite 2-D arrays of one shape")
    step = max(float(bin_px), float(d.max()) / int(max_bins), 1e-9)
    idx = np.minimum((d.ravel() / step).astype(np.int64), int(max_bins) - 1)
    n = int(idx.max()) + 1
    order = np.argsort(idx, kind="stable")
    bounds = np.searchsorted(idx[order], np.arange(n + 1))
    vals = sd.ravel()[order]
    g = np.full(n, -np.inf)
    for k in range(n):
        if bounds[k + 1] > bounds[k]:
            g[k] = np.median(vals[bounds[k]:bounds[k + 1]])
    g = np.maximum(np.maximum.accumulate(g), 0.0)
    return (np.arange(n) + 0.5) * step, g


class _MoveCost:
    """Seconds of a target: fixed part + weight x move time at the distance from the nearest anchor.

    The anchor distance is kept on a grid of ``step`` pixels (travel cost needs no finer
    resolution; a full-resolution update per pick would cost H x W per μ-path chosen)."""

    def __init__(self, shape, n_cols, pixel_size_m, target_time_s, move_table, weight, step=4):
        self.step = int(step)
        self.h, self.nc = shape[0], n_cols
        hc, wc = -(-self.h // self.step), -(-self.nc // self.step)
        self.rc = (np.arange(hc) * self.step + (self.step - 1) / 2.0)[:, None]
        self.cc = (np.arange(wc) * self.step + (self.step - 1) / 2.0)[None, :]
        self.dy, self.dx = pixel_size_m
        self.D = np.full((hc, wc), np.inf)
        self.t0 = float(target_time_s)
        self.weight = float(weight)
        d_tab, t_tab = (np.asarray(v, float) for v in move_table)
        if d_tab.ndim != 1 or d_tab.shape != t_tab.shape or len(d_tab) < 2 or np.any(d_tab <= 0):
            raise InputError("move_table must be two 1-D arrays (distances > 0 in m, times in s) of equal length >= 2")
        self.log_d, self.t_tab = np.log(d_tab), t_tab

    def add_anchor(self, row, col):
        d = np.hypot((self.rc - row) * self.dy, (self.cc - col) * self.dx)
        np.minimum(self.D, d, out=self.D)

    def cost(self):
        """Seconds of every candidate start ``(row, col_start)``, shape ``(rows, n_cols)``."""
        dist = np.maximum(self.D, np.exp(self.log_d[0]))
        mv = np.interp(np.log(dist), self.log_d, self.t_tab)
        c = self.t0 + self.weight * mv
        return np.repeat(np.repeat(c, self.step, 0)[:self.h], self.step, 1)[:, :self.nc]


def select_mupaths(measured, activity, n, length_px, *, alpha=2.0, origin_px=None, pixel_size_m=None,
                   target_time_s=None, move_table=None, travel_weight=1.0, seed=0, std=None, std_distance_px=None,
                   std_power=1.0, area_power=1.0):
    """Choose ``n`` μ-paths by the largest information per second, greedily (module docstring).

    Without ``std`` a pixel's information is ``a d^alpha`` (rule ``erd``); with it
    ``a σ_eff^std_power d^area_power``, the std carried through the batch by :func:`std_profile`
    (rule ``std_slope``).

    Parameters
    ----------
    measured : ndarray of bool (rows, cols)
        Pixels already measured or planned (the new μ-paths stay off them).
    activity : ndarray (rows, cols)
        Local activity of the current estimate (:func:`activity_map`; ones before any data).
    n : int
        μ-paths to choose (fewer if no free place of ``length_px`` is left).
    length_px : int
        Length of a μ-path along a row.
    alpha : float
        Exponent of the distance in the information.
    origin_px : (float, float), optional
        ``(row, col)`` where the stage is when the round starts (travel anchor).
    pixel_size_m : (float, float), optional
        ``(dy, dx)``; with ``target_time_s`` and ``move_table`` it turns on the travel cost.
    target_time_s : float, optional
        Seconds of one μ-path apart from its move (engage, pre-scan, scan, tip-up).
    move_table : (ndarray, ndarray), optional
        Move time (s) against distance (m), as :func:`afmscan.sim.predict.move_time_table`
        gives it; interpolated in log distance.
    travel_weight : float
        Weight of the move time in the cost (0: information alone).
    seed : int
        Breaks ties (a relative jitter of 1e-9 on the information).
    std : ndarray (rows, cols), optional
        Posterior std of the current estimate (any unit: only its shape matters).
    std_distance_px : ndarray (rows, cols), optional
        Distance (px) of every pixel to the samples ``std`` was computed from (default: to
        ``measured``); where ``measured`` holds more (planned μ-paths), the std is lowered by
        the proxy ``g(d) / g(std_distance_px)``.
    std_power : float
        Exponent of the std in the information.
    area_power : float
        With ``std``: exponent of the distance in the information (the area a new sample
        takes over; 0: the std and the activity alone).

    Returns
    -------
    ndarray of int (k, 3)
        ``(row, col_start, length_px)`` in the order chosen, ``k <= n``.

    Examples
    --------
    >>> import numpy as np
    >>> m = np.zeros((8, 16), bool); m[0, :] = True
    >>> int(select_mupaths(m, np.ones((8, 16)), 1, 4)[0, 0])     # the row farthest from the data
    7
    >>> sd = np.ones((8, 16)); sd[3, 8:12] = 5.0                # most uncertain: row 3, cols 8-11
    >>> select_mupaths(m, np.ones((8, 16)), 1, 4, std=sd, area_power=0).tolist()
    [[3, 8, 4]]
    """
    m = np.array(measured, bool)
    if m.ndim != 2:
        raise InputError("measured must be a 2-D boolean mask")
    h, w = m.shape
    act = np.asarray(activity, float)
    if act.shape != m.shape or not np.all(np.isfinite(act)) or np.any(act < 0):
        raise InputError(f"activity must be finite, >= 0 and of the mask's shape {m.shape}")
    n = check_int(n, "the number of μ-paths", minimum=0)
    L = check_int(length_px, "length_px", minimum=1)
    if L > w:
        raise InputError(f"length_px {L} is longer than the row ({w} px)")
    alpha = float(alpha)
    rng = np.random.default_rng(seed)
    act = act * (1.0 + 1e-9 * rng.random(act.shape))
    d = _distance(m)
    if std is None:
        def info(sl):
            return act[sl] * d[sl] ** alpha
    else:
        sd = np.asarray(std, float)
        if sd.shape != m.shape or not np.all(np.isfinite(sd)) or np.any(sd < 0):
            raise InputError(f"std must be finite, >= 0 and of the mask's shape {m.shape}")
        d_ref = d.copy() if std_distance_px is None else np.asarray(std_distance_px, float)
        if d_ref.shape != m.shape:
            raise InputError(f"std_distance_px must have the mask's shape {m.shape}")
        d_tab, g_tab = std_profile(sd, d_ref)
        floor = max(float(g_tab.max()) * 1e-6, np.finfo(float).tiny)
        g_ref = np.maximum(np.interp(d_ref, d_tab, g_tab), floor)
        base = act * (sd / g_ref) ** float(std_power)

        def info(sl):
            return base[sl] * np.maximum(np.interp(d[sl], d_tab, g_tab), 0.0) ** float(std_power) \
                * d[sl] ** float(area_power)
    I = info(np.s_[:, :])
    nc = w - L + 1
    cost = None
    if pixel_size_m is not None and target_time_s is not None and move_table is not None and travel_weight > 0:
        cost = _MoveCost((h, w), nc, pixel_size_m, target_time_s, move_table, travel_weight)
        if origin_px is not None:
            cost.add_anchor(*origin_px)

    def scores(r0, r1):
        cs = np.zeros((r1 - r0, w + 1))
        np.cumsum(I[r0:r1], axis=1, out=cs[:, 1:])
        cm = np.zeros((r1 - r0, w + 1), np.int64)
        np.cumsum(m[r0:r1], axis=1, out=cm[:, 1:])
        s = cs[:, L:] - cs[:, :-L]
        return np.where(cm[:, L:] - cm[:, :-L] == 0, s, -np.inf)

    S = scores(0, h)
    chosen = []
    cc = np.arange(w)
    for _ in range(n):
        ratio = S if cost is None else S / cost.cost()
        idx = int(np.argmax(ratio))
        r, c0 = divmod(idx, nc)
        if not np.isfinite(ratio[r, c0]):
            break                                      # no free place of L pixels is left
        chosen.append((r, c0, L))
        m[r, c0:c0 + L] = True
        # the distance falls only where the new path is nearer than the old nearest sample
        R = int(np.ceil(min(float(d.max()), h + w))) + 1
        r0, r1 = max(0, r - R), min(h, r + R + 1)
        q0, q1 = max(0, c0 - R), min(w, c0 + L + R)
        dr = (np.arange(r0, r1) - r)[:, None]
        dc = np.maximum(0, np.maximum(c0 - cc[q0:q1], cc[q0:q1] - (c0 + L - 1)))[None, :]
        np.minimum(d[r0:r1, q0:q1], np.sqrt(dr * dr + dc * dc), out=d[r0:r1, q0:q1])
        I[r0:r1, q0:q1] = info(np.s_[r0:r1, q0:q1])
        S[r0:r1] = scores(r0, r1)
        if cost is not None:
            cost.add_anchor(r, c0)
            cost.add_anchor(r, c0 + L - 1)
    return np.asarray(chosen, np.int64).reshape(-1, 3)


def order_round(segments, shape, size_m, origin_m, ordering="best"):
    """Order one round's μ-paths for short travel from ``origin_m`` (where the stage is).

    Returns
    -------
    segments : ndarray (k, 3)
        In visit order.
    used : str
        The ordering kept (``best``: the shortest of every ordering).
    travel_m : float
        Straight-line travel of the round from ``origin_m``.
    """
    segs = np.asarray(segments, np.int64).reshape(-1, 3)
    h, w = shape
    dx, dy = size_m[0] / w, size_m[1] / h
    starts = np.column_stack([segs[:, 1] * dx, segs[:, 0] * dy]).astype(float)
    ends = np.column_stack([(segs[:, 1] + segs[:, 2] - 1) * dx, segs[:, 0] * dy]).astype(float)
    if not len(segs):
        return segs, "none", 0.0
    tried = ORDERINGS if ordering == "best" else (ordering,)
    orders = {name: order_targets(starts, ends, name, origin_m=origin_m) for name in tried}
    travels = {name: travel_m(starts, ends, o, origin_m) for name, o in orders.items()}
    used = min(travels, key=travels.get)
    return segs[orders[used]], used, travels[used]


def plan_adaptive(shape, size_m, fraction=0.1, seed=0, mupath_length_m=None, config=None, ordering="best",
                  target_time_s=None, move_table=None):
    """The adaptive plan as far as it is known before the scan: every round on a flat estimate.

    The first round is exactly what an adaptive scan starts with; the later rounds are what
    the rule would choose if every estimate were flat (a featureless specimen). A scan
    replaces them with choices from its data (:func:`afmscan.sim.adaptive_scan.simulate_adaptive_scan`),
    so this plan's time and travel are the prediction, its later μ-paths only an example.

    Returns
    -------
    ScanPlan
        Pattern ``"adaptive"``, segments in visit order (round after round) and ``rounds``:
        ``{"round_of_target": ndarray, "counts": list, "config": dict, "known_rounds": 1 or 2}``.
    """
    cfg = config or AdaptiveConfig()
    if ordering not in ORDERINGS + ("best",):
        raise InputError(f"unknown ordering {ordering!r}; use best or one of {', '.join(ORDERINGS)}")
    (h, w), size_m, L = check_plan_geometry(shape, size_m, "mupath", mupath_length_m)
    seed = check_int(seed, "seed", minimum=0)
    n_total = adaptive_budget((h, w), fraction, L)
    counts = round_schedule(n_total, cfg.first_round, cfg.round_size, cfg.pipelined)
    dx, dy = size_m[0] / w, size_m[1] / h
    origin = np.array([(w - 1) * dx / 2.0, (h - 1) * dy / 2.0])
    measured = np.zeros((h, w), bool)
    flat = np.ones((h, w))
    segs_all, round_of, travel, used = [], [], 0.0, set()
    for k, cnt in enumerate(counts):
        segs = select_mupaths(measured, flat, cnt, L, alpha=cfg.alpha, origin_px=(origin[1] / dy, origin[0] / dx),
                              pixel_size_m=(dy, dx), target_time_s=target_time_s, move_table=move_table,
                              travel_weight=cfg.travel_weight, seed=round_seed(seed, k))
        segs, u, t = order_round(segs, (h, w), size_m, origin, ordering)
        for r, c0, n in segs:
            measured[r, c0:c0 + n] = True
        if len(segs):
            origin = np.array([(segs[-1, 1] + segs[-1, 2] - 1) * dx, segs[-1, 0] * dy])
        segs_all.append(segs)
        round_of.append(np.full(len(segs), k))
        travel += t
        used.add(u)
    segs = np.concatenate(segs_all) if segs_all else np.zeros((0, 3), np.int64)
    rounds = {"round_of_target": np.concatenate(round_of).astype(np.int64), "counts": counts,
              "config": asdict(cfg), "known_rounds": 1 + cfg.lag}
    name = "per round: " + "/".join(sorted(used))
    return ScanPlan((h, w), size_m, "adaptive", float(fraction), segs, measured, name, float(travel),
                    {name: float(travel)}, int(seed), rounds)


def round_seed(seed, k):
    """The seed of round ``k``'s tie-breaking."""
    return [int(seed), 18, int(k)]
