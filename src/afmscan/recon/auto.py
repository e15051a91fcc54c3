"""Self-tuning reconstruction: the measured samples choose the prior and its weight.

:func:`auto_reconstruct` holds out part of the samples (whole μ-paths or lines for path
data, single points for point data, chosen with a seeded generator), fits every candidate
on the rest, scores each on the held-out samples (RMS of the prediction error through the
same forward operator), and refits the winner on all the samples, warm-started from its
held-out fit. The candidates span

* the smooth prior: thin-plate splines (:mod:`.thin_plate`) at two smoothing weights;
* the sparse priors: frequency-weighted and plain DCT ℓ1 (:mod:`.dct_bp`), the last stages
  of each continuation path giving three λ for the price of one run; a path stops when the
  held-out error rises;
* DCT + isotropic TV (:mod:`.tv`, ADMM);
* blends ``α x_sparse + (1 - α) x_smooth`` of the best sparse and the best smooth fit,
  α in ``BLEND_WEIGHTS``: both fits already exist, so scoring a blend costs nothing.

The choice, its parameters and every candidate's held-out error come back in a
:class:`ReconResult`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .._shared.errors import InputError
from . import dct_bp, thin_plate, tv
from .offgrid import sample_operator

__all__ = ["ReconResult", "auto_reconstruct", "holdout_split", "sample_groups",
           "HOLDOUT_FRACTION", "BLEND_WEIGHTS", "HYBRID_THRESHOLDS", "CANDIDATES", "DEFAULT_CANDIDATES", "TPS_SMOOTHING", "MIN_GROUP", "SMOOTH_PREFERENCE", "ENERGY_PREFERENCE"]

#: Share of the samples (or of the paths) held out for scoring.
HOLDOUT_FRACTION = 0.15

#: Blend weights of the sparse fit scored against the pure fits (0 and 1 are the pure fits).
BLEND_WEIGHTS = (0.25, 0.5, 0.75)

#: A thin-plate-energy fit must beat the Laplacian-energy spline's held-out RMS by this
#: factor to be the smooth candidate (the Laplacian energy matches scikit-image's biharmonic
#: within 0.1 dB in 29 of 32 calibration cases; the thin-plate energy wins by 2.5-3.6 dB on
#: one calibration map, PTO, and loses 0.2-0.6 dB on μ-paths of the others). Set on the
#: calibration maps.
ENERGY_PREFERENCE = 0.9

#: Tolerance of the held-out thin-plate fits (the refit uses the solver's 1e-7).
TRAIN_TOL = 1e-6

#: Thresholds (in RMS units of the sparse-minus-smooth difference) of the "hybrid"
#: candidates: the smooth fit plus the soft-thresholded difference, i.e. the sparse fit's
#: large departures (edges, gratings) without its small ones (background mottle).
HYBRID_THRESHOLDS = (0.5, 1.0, 2.0)

#: Smoothing weights of the thin-plate candidates (see :func:`.thin_plate.thin_plate`), in
#: the order they are fitted (each warm-starts the next), per hold-out kind. Held-out whole
#: paths favour over-smoothed fits (on 2 of the 4 calibration maps the smoothest scored best
#: on held-out paths and worst on the image, by up to 0.5 dB), so path data get the
#: interpolating spline only.
TPS_SMOOTHING = {"points": (1.0, 0.1, 0.01), "paths": (0.01,)}

#: Runs of at least this many samples along a row make the data "path" data.
MIN_GROUP = 4

#: A sparse candidate or blend must beat the best smooth candidate's held-out RMS by this
#: factor to be chosen, per hold-out kind: near-ties go to the smooth prior, which never
#: mottles the background (SSIM). Held-out paths are a biased judge: on the calibration
#: maps a DCT + TV fit scored 30 % below the thin plate on held-out paths of the gold STM map
#: and was 2.3 dB worse on the image, while real wins (the grating) score 60-70 % below.
#: Both factors were set on the calibration maps.
SMOOTH_PREFERENCE = {"points": 0.95, "paths": 0.60}


@dataclass(frozen=True)
class ReconResult:
    """A reconstruction and how it was chosen.

    Attributes
    ----------
    image : ndarray of float64
        The reconstructed heights, metres.
    method : str
        The chosen candidate: ``"tps"``, ``"wbp"``, ``"bp"``, ``"bp-tv"``, ``"blend"`` or
        ``"hybrid"``.
    params : dict
        Its parameters (``smoothing``; ``lam`` as a fraction of the height range;
        for a blend ``alpha`` and the two parts).
    holdout_rms_m : float
        RMS error of the chosen candidate on the held-out samples, metres (fitted without
        them).
    holdout_rel : float
        The same over the RMS of the held-out heights about their mean.
    candidates : list of dict
        ``name``, ``params``, ``holdout_rms_m`` of every candidate scored.
    holdout : dict
        ``kind`` ("paths" or "points"), ``n_groups``, ``n_held`` samples, ``seed``.
    operator : str
        The forward operator (``"bilinear"`` or ``"nearest"``).
    time_s : float
        Wall time of the whole selection and refit.
    """

    image: np.ndarray = field(repr=False)
    method: str
    params: dict
    holdout_rms_m: float
    holdout_rel: float
    candidates: list
    holdout: dict
    operator: str
    time_s: float

    def summary(self):
        """JSON-able dict of everything but the image (for reports)."""
        return {"method": self.method, "params": dict(self.params),
                "holdout_rms_m": self.holdout_rms_m, "holdout_rel": self.holdout_rel,
                "candidates": [dict(c) for c in self.candidates], "holdout": dict(self.holdout),
                "operator": self.operator, "time_s": self.time_s}


def sample_groups(rows, cols):
    """Label runs of consecutive samples that follow one row (μ-paths, lines).

    Sample ``k`` continues the run of sample ``k - 1`` when it lies on the same row (within
    half a pixel) and at most 1.5 px further along it, in the order given (a scan's
    order; row-major for a mask).

    Returns
    -------
    ndarray of int64
        Group label per sample, 0, 1, ... in order of appearance.
    """
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    if r.size == 0:
        return np.zeros(0, np.int64)
    dr = np.abs(np.diff(r))
    dc = np.abs(np.diff(c))
    cont = (dr < 0.5) & (dc > 0) & (dc <= 1.5)
    return np.concatenate([[0], np.cumsum(~cont)]).astype(np.int64)


def holdout_split(rows, cols, fraction=HOLDOUT_FRACTION, seed=0):
    """Choose the held-out samples: whole paths for path data, points otherwise.

    Data are path data when at least half the samples lie in runs of ``MIN_GROUP`` or
    more (:func:`sample_groups`); then whole runs are held out (short runs of path data,
    e.g. single points among paths, are held out like runs). The choice depends only on
    the positions, ``fraction`` and ``seed``.

    Parameters
    ----------
    rows, cols : array_like, shape (n,)
        Sample positions (pixel units), in acquisition order.
    fraction : float
        Share of the groups to hold out, in (0, 0.5].
    seed : int

    Returns
    -------
    held : ndarray of bool, shape (n,)
    info : dict
        ``kind``, ``n_groups``, ``n_held``, ``seed``.

    Raises
    ------
    ValueError
        For a fraction outside (0, 0.5] or fewer than 8 samples.
    """
    if not (0 < fraction <= 0.5):
        raise InputError(f"holdout fraction must be in (0, 0.5], got {fraction!r}")
    g = sample_groups(rows, cols)
    n = g.size
    if n < 8:
        raise InputError(f"auto needs at least 8 samples to hold some out, got {n}")
    sizes = np.bincount(g)
    in_runs = float(np.sum(sizes[sizes >= MIN_GROUP])) / n
    rng = np.random.default_rng(seed)
    if in_runs >= 0.5 and sizes.size >= 8:
        kind = "paths"
        k = max(1, int(round(fraction * sizes.size)))
        pick = np.zeros(sizes.size, bool)
        pick[rng.choice(sizes.size, k, replace=False)] = True
        held = pick[g]
        n_groups = int(sizes.size)
    else:
        kind = "points"
        k = max(1, int(round(fraction * n)))
        held = np.zeros(n, bool)
        held[rng.choice(n, k, replace=False)] = True
        n_groups = n
    return held, {"kind": kind, "n_groups": n_groups, "n_held": int(held.sum()), "seed": int(seed)}


def _hybrid(x_sparse, x_smooth, tau):
    """x_smooth + soft(x_sparse - x_smooth, tau · RMS of the difference)."""
    dlt = x_sparse - x_smooth
    thr = tau * float(np.sqrt(np.mean(dlt * dlt)))
    return x_smooth + np.sign(dlt) * np.maximum(np.abs(dlt) - thr, 0.0)


def _rms(test, x):
    return float(np.sqrt(np.mean((test.forward(x) - test.values) ** 2)))


#: Candidate families :func:`auto_reconstruct` tries by default.
CANDIDATES = ("tps", "wbp", "bp", "bp-tv")

#: The families tried when none are named (all of them: DCT + TV is the only prior that
#: beats biharmonic on both PSNR and SSIM on step-like maps, e.g. squares and holes).
DEFAULT_CANDIDATES = CANDIDATES


def auto_reconstruct(values, rows, cols, shape, *, operator="bilinear", seed=0,
                     holdout_fraction=HOLDOUT_FRACTION, noise_m=None, budget="fast",
                     candidates=DEFAULT_CANDIDATES):
    """Reconstruct with the prior and weight chosen on held-out samples.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights, metres.
    rows, cols : array_like, shape (n,)
        Where they were measured, pixel units (fractional allowed), in acquisition order
        (paths are recognised as runs of consecutive samples along a row).
    shape : tuple of int
        ``(rows, cols)`` of the output image.
    operator : {"bilinear", "nearest"}
        Forward operator of every candidate and of the scoring.
    seed : int
        Seed of the held-out choice (same seed, same samples, same answer).
    holdout_fraction : float
        Share of the paths (or points) held out (default ``HOLDOUT_FRACTION`` = 0.15).
    noise_m : float, optional
        Known noise level in metres, for the sparse candidates' base λ.
    budget : {"fast", "full"}
        ``"fast"``: the held-out fits run shortened solvers (the refit runs in full);
        ``"full"``: every fit runs the solvers' defaults.
    candidates : sequence of str
        Families to try besides the thin plate (always tried): ``"wbp"``, ``"bp"``, ``"bp-tv"``
        (default :data:`DEFAULT_CANDIDATES`; all: :data:`CANDIDATES`).

    Returns
    -------
    ReconResult

    Raises
    ------
    ValueError
        Bad samples (see :func:`afmscan.recon.offgrid.sample_operator`), fewer than 8
        samples, or a bad ``holdout_fraction`` / ``budget``.
    """
    t0 = time.perf_counter()
    if budget not in ("fast", "full"):
        raise InputError(f"budget must be 'fast' or 'full', got {budget!r}")
    bad = [c for c in candidates if c not in CANDIDATES]
    if bad:
        raise InputError(f"unknown auto candidate {bad[0]!r}; use {', '.join(CANDIDATES)}")
    op = sample_operator(values, rows, cols, shape, operator)
    if op.is_complete:
        return ReconResult(op.image(), "measured", {}, 0.0, 0.0, [],
                           {"kind": "none", "n_groups": 0, "n_held": 0, "seed": int(seed)},
                           operator, time.perf_counter() - t0)
    held, hinfo = holdout_split(op.rows, op.cols, holdout_fraction, seed)
    train, test = op.subset(~held), op.subset(held)
    fast = budget == "fast"
    cands = {}

    def add(name, params, x):
        cands[(name, tuple(sorted(params.items())))] = (name, params, x, _rms(test, x))

    # smooth priors: the Laplacian-energy spline (scikit-image's biharmonic, within 0.1 dB)
    # and the thin-plate-energy chain (planes exact; each smoothing warm-starts the next)
    mg_cache = {}
    x = thin_plate._fit(train, smoothing=0.01, tol=TRAIN_TOL, cache=mg_cache, energy="laplacian")
    add("tps", {"smoothing": 0.01, "energy": "laplacian"}, x)
    x_prev = None
    for s in TPS_SMOOTHING[hinfo["kind"]]:
        # converged fits (the solver's tolerance, 1e-7): an under-converged thin plate scores
        # too high on held-out paths and hands the choice to a sparse prior (seen on the
        # calibration maps, by 5 dB)
        x = thin_plate._fit(train, smoothing=s, tol=TRAIN_TOL, x0=x_prev, cache=mg_cache,
                            energy="thin-plate")
        add("tps", {"smoothing": s, "energy": "thin-plate"}, x)
        x_prev = x
    # sparse priors: weighted and plain DCT l1, last three continuation stages each, a run
    # stopping when the held-out error rises
    def on_stage_for(name):
        best = {"err": np.inf}

        def on_stage(lam, x):
            e = _rms(test, x)
            add(name, {"lam": lam}, x)
            worse = e > best["err"]
            best["err"] = min(best["err"], e)
            return worse
        return on_stage

    for name, weights in (("wbp", "frequency"), ("bp", "uniform")):
        if name in candidates or (name == "wbp" and "bp-tv" in candidates):
            dct_bp._fit(train, noise_m=noise_m, weights=weights, n_iter=80 if fast else 150,
                        n_stages=8, keep_stages=3, callback=on_stage_for(name))
    if "bp-tv" in candidates:
        # DCT + isotropic TV (ADMM), default weights, warm-started from the best DCT fit
        wbp_best = min((c for c in cands.values() if c[0] == "wbp"), key=lambda c: c[3])
        x = tv._fit(train, mode="isotropic", noise_m=noise_m, lam_dct_on=True,
                    n_iter=60 if fast else 200, x0=wbp_best[2])
        add("bp-tv", {"lam": None, "tv_ratio": tv.TV_RATIO}, x)
        if "wbp" not in candidates:
            cands = {k: v for k, v in cands.items() if v[0] != "wbp"}
    # blends of the best sparse and the best smooth fit
    # the smooth winner: the Laplacian energy unless a thin-plate fit beats it by the factor
    lap = next(c for c in cands.values() if c[0] == "tps" and c[1]["energy"] == "laplacian")
    smooth = min((c for c in cands.values() if c[0] == "tps"), key=lambda c: c[3])
    if smooth is not lap and smooth[3] > ENERGY_PREFERENCE * lap[3]:
        smooth = lap
    sparse = min((c for c in cands.values() if c[0] != "tps"), key=lambda c: c[3], default=None)
    for a in BLEND_WEIGHTS if sparse is not None else ():
        xb = a * sparse[2] + (1 - a) * smooth[2]
        cands[("blend", a)] = ("blend", {"alpha": a, "sparse": sparse[0],
                                         "sparse_params": sparse[1], "smooth_params": smooth[1]},
                               None, _rms(test, xb))
    for tau in HYBRID_THRESHOLDS if sparse is not None else ():
        cands[("hybrid", tau)] = ("hybrid", {"tau": tau, "sparse": sparse[0],
                                             "sparse_params": sparse[1],
                                             "smooth_params": smooth[1]},
                                  None, _rms(test, _hybrid(sparse[2], smooth[2], tau)))
    name, params, x_train, err = min(cands.values(), key=lambda c: c[3])
    if name == "tps" or err > SMOOTH_PREFERENCE[hinfo["kind"]] * smooth[3]:
        name, params, x_train, err = smooth

    def refit(nm, pr, x_start):
        if nm == "tps":
            return thin_plate._fit(op, smoothing=pr["smoothing"], x0=x_start,
                                   energy=pr["energy"])
        if nm in ("wbp", "bp"):
            # a cold start with the full continuation: warm starts from the held-out fit lost
            # up to 4 dB on a grating (its sparse coefficients need the continuation)
            return dct_bp._fit(op, lam=pr["lam"], weights="frequency" if nm == "wbp" else "uniform",
                               n_iter=120 if fast else 150, n_stages=8)
        return tv._fit(op, mode="isotropic", noise_m=noise_m, lam_dct_on=True,
                       n_iter=60 if fast else 200, x0=x_start)

    if name in ("blend", "hybrid"):
        xs = refit(sparse[0], sparse[1], sparse[2])
        xt = refit("tps", smooth[1], smooth[2])
        image = (params["alpha"] * xs + (1 - params["alpha"]) * xt if name == "blend"
                 else _hybrid(xs, xt, params["tau"]))
    else:
        image = refit(name, params, x_train)
    spread = float(np.sqrt(np.mean((test.values - test.values.mean()) ** 2)))
    table = [{"name": c[0], "params": c[1], "holdout_rms_m": c[3]} for c in cands.values()]
    return ReconResult(image, name, params, err, err / spread if spread > 0 else float("nan"),
                       table, hinfo, operator, time.perf_counter() - t0)
