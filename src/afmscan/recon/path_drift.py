"""A continuous trace's z drift, estimated from where the trace passes close to itself and removed.

A continuous path (a spiral, a rosette, ...: :mod:`afmscan.plan.paths`) is one trace of samples in
time; the instrument's z drift adds a slowly varying height ``d(t)`` to every sample (on
``npxy100a-2019`` a random walk of 0.7 nm/sqrt(s): a 20 % path takes twice as long as a 10 % one
and carries about 1.4 times the drift). As in non-raster AFM drift correction (Meyer et al.,
Ultramicroscopy 137, 2014) the evidence is pairs of samples close in space but far apart in time
(where the trace crosses itself, or its neighbouring pass): for such a pair
``h_i - h_j = d(t_i) - d(t_j) + (surface change over the gap) + noise``. ``d`` is piecewise
linear in time (knots every ``knot_s``), of mean zero, with a random-walk smoothness term (first
differences of the knots about their mean, so that a steady rate is free: the instrument's drift is a
rate plus a random walk), fitted by Tukey-reweighted least squares (pairs across a step of the
surface are down-weighted) to the pair differences (:func:`estimate_trace_drift`).

Where the pass-to-pass pairs straddle the specimen's edges the surface share dominates and the
estimate is wrong (the grating at 10 %: the square spiral lost 8 dB to it), so
:func:`correct_trace_drift` gates it by held-out evidence: the trace is held out in chunks as
``auto`` holds it out (:func:`afmscan.recon.auto.trace_chunks`; a jump, e.g. between the lines of
``rotated-lines``, starts a new chunk), the drift is
estimated from the training samples only, and the correction is kept only when the held-out
samples are predicted better (lower RMS error, in every fold) from the corrected training samples
than from the raw ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.spatial import cKDTree

from .._shared.errors import InputError
from .auto import trace_chunks
from .methods import reconstruct_method as reconstruct

__all__ = ["TraceDrift", "TraceDriftResult", "estimate_trace_drift", "correct_trace_drift"]

#: Knot spacing of the drift along time (s).
KNOT_S = 0.25
#: Weight of the random-walk smoothness term (scaled by the pairs' weight per knot).
SMOOTHING = 1.0
#: The drift's steady rate is left out of the smoothness term (it penalises the first differences
#: about their mean): the instrument's z drift is a linear rate plus a random walk, and a penalty on
#: the raw differences shrinks the rate. On a trace that sweeps the field once (zigzag, rotated
#: lines) the rate's share of the drift shows as a tilt along the slow axis, and it was most of the
#: estimate's error (512², 20 %: 1.21 of 1.31 nm rms on the zigzag, issue 27).
FREE_RATE = True
#: Tukey-reweighting passes.
N_IRLS = 6
#: At most this many pairs per sample (a random subset beyond; reproducible).
MAX_PAIRS_PER_SAMPLE = 8
#: Fewer pairs than this per knot (far apart in time, within the radius) widen the radius ...
MIN_PAIRS_PER_KNOT = 4
#: ... by this factor, at most :data:`MAX_WIDEN` times: a trace whose passes never cross and lie
#: farther apart than its chunk length (the square spiral at 512², 20 %: passes 5.1 px apart,
#: chunks 4 px) has no pairs at the chunk length, and its drift could not be fitted at all.
WIDEN_FACTOR = 1.5
MAX_WIDEN = 2
#: Held-out folds of the gate; the correction is kept when every fold's held-out RMS falls.
GATE_FOLDS = 2
#: Share of the trace's chunks each gate fold holds out.
GATE_FRACTION = 0.2
#: The gate's reconstruction method (plain DCT: the cheapest, and what auto picks on most traces).
GATE_METHOD = "bp"


@dataclass(frozen=True)
class TraceDrift:
    """A drift estimated along a trace's time (:func:`estimate_trace_drift`).

    ``knot_t_s`` and ``knot_m``: the piecewise-linear drift's knots (s, m; mean of the knots zero);
    ``n_pairs``: the pairs of samples it was fitted to; ``radius_px``: the pair radius used (pixels).
    """

    knot_t_s: np.ndarray
    knot_m: np.ndarray
    n_pairs: int
    radius_px: float = float("nan")

    def at(self, t_s):
        """The drift at times ``t_s`` (m; held constant beyond the knots)."""
        return np.interp(np.asarray(t_s, np.float64), self.knot_t_s, self.knot_m)


@dataclass(frozen=True)
class TraceDriftResult:
    """What :func:`correct_trace_drift` did: ``heights_m`` (corrected if ``applied``, else the input),
    the full-trace ``drift`` (None when refused before fitting), the held-out RMS errors per fold
    without and with the correction, and ``reason``."""

    heights_m: np.ndarray
    applied: bool
    drift: TraceDrift | None
    heldout_rms_raw_m: tuple
    heldout_rms_corrected_m: tuple
    reason: str

    def summary(self):
        """JSON-ready diagnostics."""
        d = None if self.drift is None else self.drift.knot_m
        return {"applied": self.applied, "reason": self.reason,
                "heldout_rms_raw_m": [float(v) for v in self.heldout_rms_raw_m],
                "heldout_rms_corrected_m": [float(v) for v in self.heldout_rms_corrected_m],
                "drift_rms_m": None if d is None else float(np.sqrt(np.mean(d * d))),
                "drift_ptp_m": None if d is None else float(np.ptp(d)),
                "n_pairs": None if self.drift is None else self.drift.n_pairs,
                "radius_px": None if self.drift is None else float(self.drift.radius_px)}


def _check(heights_m, rows, cols, t_s):
    h, r, c, t = (np.asarray(a, np.float64).ravel() for a in (heights_m, rows, cols, t_s))
    if not (len(h) == len(r) == len(c) == len(t)):
        raise InputError(f"heights, rows, cols and t_s must have one length, got {len(h)}, {len(r)}, {len(c)}, "
                         f"{len(t)}")
    if len(h) < 8:
        raise InputError(f"the trace drift needs at least 8 samples, got {len(h)}")
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(r)) and np.all(np.isfinite(c)) and np.all(np.isfinite(t))):
        raise InputError("heights, rows, cols and t_s must be finite")
    return h, r, c, t


def estimate_trace_drift(heights_m, rows, cols, t_s, *, radius_px=None, knot_s=KNOT_S, smoothing=SMOOTHING,
                         n_irls=N_IRLS, seed=0, free_rate=FREE_RATE):
    """Estimate a trace's z drift from pairs of samples close in space and far apart in time.

    Parameters
    ----------
    heights_m, rows, cols, t_s : array_like, shape (n,)
        The samples' heights (m), positions (pixels) and times (s).
    radius_px : float, optional
        Pairs at most this far apart (pixels; default: the trace's chunk length
        :func:`afmscan.recon.auto.trace_chunks`, about a pass-to-pass pitch, at least 1.5).
        Pairs closer in time than the trace takes to run 4 radii are left out (same pass). With
        fewer than :data:`MIN_PAIRS_PER_KNOT` pairs per knot the radius grows by
        :data:`WIDEN_FACTOR`, at most :data:`MAX_WIDEN` times (the one used is returned).
    knot_s : float
        Knot spacing of the piecewise-linear drift (s).
    smoothing : float
        Weight of the first-difference (random-walk) term.
    free_rate : bool
        Penalise the first differences about their mean, so that a steady drift rate costs
        nothing (:data:`FREE_RATE`); False: the raw first differences.
    n_irls : int
        Tukey-reweighting passes.
    seed : int
        Seeds the subset of pairs when there are more than :data:`MAX_PAIRS_PER_SAMPLE` per sample.

    Returns
    -------
    TraceDrift

    Raises
    ------
    InputError
        For mismatched lengths, non-finite values, fewer than 8 samples or a non-positive ``knot_s``.

    Examples
    --------
    >>> import numpy as np
    >>> c = np.tile(np.r_[np.arange(100.0), np.arange(99.0, -1, -1)], 4)     # one row, out and back 4 times
    >>> r = np.zeros_like(c); t = np.arange(c.size) * 5e-3
    >>> drift = 2e-9 * np.sin(t / 1.5)
    >>> est = estimate_trace_drift(1e-9 * np.sin(c / 6) + drift, r, c, t)
    >>> bool(np.std(est.at(t) - drift) < 0.2 * np.std(drift))
    True
    """
    h, r, c, t = _check(heights_m, rows, cols, t_s)
    if not knot_s > 0:
        raise InputError(f"knot_s must be > 0 s, got {knot_s!r}")
    n = len(h)
    if radius_px is None:
        radius_px = trace_chunks(r, c)[1]
    radius_px = max(1.5, float(radius_px))
    t0 = float(t.min())
    K = int(np.ceil((t.max() - t0) / knot_s)) + 1
    K = max(K, 2)
    u = (t - t0) / knot_s
    k0 = np.clip(np.floor(u).astype(np.int64), 0, K - 2)
    w1 = u - k0
    idx = np.arange(n)
    B = sparse.csr_matrix((np.r_[1 - w1, w1], (np.r_[idx, idx], np.r_[k0, k0 + 1])), shape=(n, K))
    tree = cKDTree(np.column_stack([r, c]))
    dt = np.abs(np.diff(t))
    speed = float(np.median(np.hypot(np.diff(r), np.diff(c))[dt > 0] / dt[dt > 0])) if np.any(dt > 0) else 0.0
    for widen in range(MAX_WIDEN + 1):
        if widen:
            radius_px *= WIDEN_FACTOR
        pairs = tree.query_pairs(radius_px, output_type="ndarray")
        if len(pairs) and speed > 0:
            pairs = pairs[np.abs(t[pairs[:, 0]] - t[pairs[:, 1]]) > 4 * radius_px / speed]
        if len(pairs) >= MIN_PAIRS_PER_KNOT * K:
            break
    if len(pairs) > MAX_PAIRS_PER_SAMPLE * n:
        pick = np.random.default_rng(seed).choice(len(pairs), MAX_PAIRS_PER_SAMPLE * n, replace=False)
        pairs = pairs[np.sort(pick)]
    knots_t = t0 + knot_s * np.arange(K)
    if len(pairs) < 2:
        return TraceDrift(knots_t, np.zeros(K), int(len(pairs)), radius_px)
    i, j = pairs.T
    A, y = (B[i] - B[j]).tocsr(), h[i] - h[j]
    D = sparse.diags([np.ones(K - 1), -np.ones(K - 1)], [0, 1], shape=(K - 1, K))
    Dd = D.toarray()
    if free_rate and K > 2:
        Dd = Dd - Dd.mean(axis=0, keepdims=True)           # differences about their mean: the rate is free
    DtD = Dd.T @ Dd
    GtG = np.full((K, K), 1.0 / (K * K))
    wts, d = np.ones(len(y)), np.zeros(K)
    for it in range(max(1, int(n_irls))):
        res = y - A @ d
        s = 1.4826 * np.median(np.abs(res - np.median(res))) + 1e-15
        if it:
            q = res / (4.685 * s)
            wts = np.where(np.abs(q) < 1, (1 - q * q) ** 2, 0.0)
        lam = smoothing * np.sqrt(max(wts.sum(), 1.0) / K)
        Aw = A.multiply(wts[:, None]).tocsr()
        N = (A.T @ Aw).toarray() + lam * lam * DtD + 100.0 * GtG      # K x K normal equations
        d = np.linalg.solve(N, Aw.T @ y)
    return TraceDrift(knots_t, d - d.mean(), int(len(pairs)), radius_px)


def _heldout_rms(values, rows, cols, held, shape, method):
    img = reconstruct(values[~held], rows[~held], cols[~held], shape, method=method)
    pred = ndimage.map_coordinates(img, [rows[held], cols[held]], order=1, mode="nearest")
    e = pred - values[held]
    return float(np.sqrt(np.mean((e - e.mean()) ** 2)))


def correct_trace_drift(heights_m, rows, cols, t_s, shape, *, folds=GATE_FOLDS, method=GATE_METHOD, seed=0, **options):
    """Remove a continuous trace's z drift when held-out chunks of the trace say it helps.

    For each of ``folds`` splits (a share :data:`GATE_FRACTION` of the trace's chunks,
    :func:`afmscan.recon.auto.trace_chunks`, held out at random) the drift is estimated from the training samples (:func:`estimate_trace_drift`), and
    the held-out samples are predicted (``method``, read bilinearly) from the raw and from the
    corrected training samples, each against its own held-out heights (raw; corrected by the same
    drift at their times), errors about their mean. The drift fitted to the whole trace is
    subtracted only when the corrected error is the lower in every fold.

    Parameters
    ----------
    heights_m, rows, cols, t_s : array_like, shape (n,)
        The trace's samples in acquisition order: heights (m), positions (pixels), times (s).
    shape : (int, int)
        The image grid.
    folds : int
        Held-out splits (at least 1).
    method : str
        Reconstruction method of the gate's predictions.
    seed : int
        Seeds the splits (fold ``k`` uses ``seed + k``).
    **options
        Passed to :func:`estimate_trace_drift` (``knot_s``, ``smoothing``, ...).

    Returns
    -------
    TraceDriftResult
        Not applied (reason given) when the trace has fewer than 8 chunks to hold out.

    Raises
    ------
    InputError
        As :func:`estimate_trace_drift`, or for ``folds < 1``.

    Examples
    --------
    A short trace has too few chunks to judge by, and nothing is corrected
    (tests/recon/test_path_drift.py runs a crossed serpentine):

    >>> import numpy as np
    >>> c = np.arange(20.0); t = c * 5e-3
    >>> res = correct_trace_drift(np.sin(c / 6) * 1e-9 + 2e-9 * t, 0 * c, c, t, (1, 20))
    >>> res.applied, res.reason
    (False, 'too few chunks to hold out')
    """
    h, r, c, t = _check(heights_m, rows, cols, t_s)
    if int(folds) < 1:
        raise InputError(f"folds must be >= 1, got {folds!r}")
    chunks, radius = trace_chunks(r, c)
    m = int(chunks.max()) + 1
    if m < 8:
        return TraceDriftResult(h, False, None, (), (), "too few chunks to hold out")
    raw, cor = [], []
    for k in range(int(folds)):
        pick = np.zeros(m, bool)
        pick[np.random.default_rng(seed + k).choice(m, max(1, int(round(GATE_FRACTION * m))), replace=False)] = True
        held = pick[chunks]
        est = estimate_trace_drift(h[~held], r[~held], c[~held], t[~held], radius_px=radius, seed=seed + k,
                                   **options)
        raw.append(_heldout_rms(h, r, c, held, shape, method))
        cor.append(_heldout_rms(h - est.at(t), r, c, held, shape, method))
    drift = estimate_trace_drift(h, r, c, t, radius_px=radius, seed=seed, **options)
    ok = all(b < a for a, b in zip(raw, cor))
    reason = "held-out error falls in every fold" if ok else "held-out error does not fall in every fold"
    return TraceDriftResult(h - drift.at(t) if ok else h, ok, drift, tuple(raw), tuple(cor), reason)
