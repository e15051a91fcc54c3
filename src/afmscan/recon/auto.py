"""Self-tuning reconstruction: the measured samples choose the prior and its weight.

:func:`auto_reconstruct` holds out part of the samples (whole μ-paths or lines for path
data, single points for point data, chosen with a seeded generator), fits the candidates
on the rest, scores each on the held-out samples (RMS of the prediction error through the
same forward operator), and refits the winner on all the samples. The candidates are

* the smooth priors (:mod:`.thin_plate`): the Laplacian-energy spline clipped to the range
  of the samples (scikit-image's biharmonic inpainting, within 0.02 dB on the calibration
  maps: the candidate that makes ``auto`` never worse than it) and the thin-plate-energy
  spline (planes cost nothing), warm-started from it (see below);
* the sparse priors: frequency-weighted DCT ℓ1 (:mod:`.dct_bp`), the last continuation
  stages giving several λ for the price of one run (a run stops when the held-out error
  rises); then either the thin-plate-energy spline and DCT + isotropic TV (:mod:`.tv`,
  ADMM, warm-started from the best DCT fit) or, when the weighted DCT already beats the
  Laplacian spline clearly (strongly sparse maps such as gratings: see
  :data:`SPARSE_GATE`), plain DCT ℓ1 instead;
* blends ``α x_sparse + (1 - α) x_smooth`` and "hybrids" (the smooth fit plus the
  soft-thresholded difference) of the best sparse and the best smooth fit: both fits already
  exist, so scoring them costs nothing.

By default (``selection="evidence"``) the choice follows calibrated evidence: each candidate's
held-out RMS times its measured bias (:func:`candidate_bias`, :data:`HOLDOUT_BIAS`); a non-smooth
candidate qualifies when that corrected score is below the best smooth candidate's, beats it by
:data:`EVIDENCE_Z` standard errors over the held-out groups, and keeps the held-out structural
similarity along the held-out paths (:func:`heldout_ssim`, :data:`SSIM_MARGIN`: what a held-out RMS
does not see, background mottle and lost texture); the lowest raw held-out RMS among those wins
(the corrected scores are bounds for that test, not estimates to rank by: :data:`SELECTIONS`),
else the smooth candidate. ``selection="preference"`` keeps the rule of before: a sparse candidate
must beat the best smooth one by a fixed factor (:data:`SMOOTH_PREFERENCE`); a continuous trace is
always judged that way (its bias is not calibrated). The choice, its parameters and every
candidate's raw and corrected held-out error come back in a :class:`ReconResult`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .._shared.errors import InputError
from . import dct_bp, thin_plate, tv
from .offgrid import sample_operator

__all__ = ["ReconResult", "auto_reconstruct", "holdout_split", "sample_groups", "trace_chunks", "span_extent", "is_trace",
           "TRACE_CONNECTED", "TRACE_ROW_CHANGES", "TRACE_STEP_PX",
           "HOLDOUT_FRACTION", "BLEND_WEIGHTS", "HYBRID_THRESHOLDS", "CANDIDATES",
           "DEFAULT_CANDIDATES", "TPS_SMOOTHING", "MIN_GROUP", "SMOOTH_PREFERENCE", "SELECTIONS",
           "ENERGY_PREFERENCE", "SPARSE_GATE", "HOLDOUT_BIAS", "EVIDENCE_Z", "SSIM_MARGIN",
           "SSIM_WINDOW", "candidate_bias", "heldout_ssim"]

#: Share of the samples (or of the paths) held out for scoring.
HOLDOUT_FRACTION = 0.15

#: Blend weights of the sparse fit scored against the pure fits (0 and 1 are the pure fits). Each
#: costs one application of the forward operator; 0.1 and 0.9 were added in issue 27 (a blend close
#: to the spline, whose bias is close to 1, and one close to the sparse fit).
BLEND_WEIGHTS = (0.1, 0.25, 0.5, 0.75, 0.9)

#: A thin-plate-energy fit must beat the Laplacian-energy spline's held-out RMS by this
#: factor to be the smooth candidate (the Laplacian spline is the biharmonic match; the
#: thin-plate energy wins by 1.3-5 dB on one calibration map, PTO, and loses up to 0.6 dB
#: on μ-paths of the others). Set on the calibration maps.
ENERGY_PREFERENCE = 0.9

#: Relative tolerance of the held-out thin-plate fits (the refit uses the solver's 1e-7).
TRAIN_TOL = 1e-6

#: Thresholds (in RMS units of the sparse-minus-smooth difference) of the "hybrid"
#: candidates: the smooth fit plus the soft-thresholded difference, i.e. the sparse fit's
#: large departures (edges, gratings) without its small ones (background mottle).
HYBRID_THRESHOLDS = (0.5, 1.0, 2.0)

#: Smoothing weights of the thin-plate-energy candidates (see :func:`.thin_plate.thin_plate`),
#: fitted in this order (each warm-starts the next), per hold-out kind. Held-out whole paths
#: favour over-smoothed fits, so path data get the interpolating spline only; on point data
#: 0.01 was never chosen on the calibration maps (0.1 was, on PTO), so it is not fitted.
TPS_SMOOTHING = {"points": (0.1,), "paths": (0.01,), "trace": (0.1,)}

#: Runs of at least this many samples along a row make the data "path" data.
MIN_GROUP = 4

#: The samples are one continuous trace (a spiral, a rosette, ...: :mod:`afmscan.plan.paths`)
#: when, in acquisition order, at least this share of the steps between consecutive samples are
#: at most :data:`TRACE_STEP_PX` on both axes (the rest: where the trace crosses itself and
#: skips pixels it visited before) ...
TRACE_CONNECTED = 0.9
#: ... and at least this share of those steps change row (μ-paths and lines keep to their row;
#: a zigzag's nearly horizontal passes are held out as row runs). Held-out single points or row
#: runs of a trace keep their neighbours along it, so they flatter the smooth fits (issue 27:
#: auto chose blends 4-13 dB below plain DCT on the grating's paths): a trace is held out in
#: chunks as long as its gaps are wide (:func:`trace_chunks`).
TRACE_ROW_CHANGES = 0.1

#: ``selection="preference"``: a sparse candidate, blend or hybrid must beat the best smooth
#: candidate's held-out RMS by this factor to be chosen, per hold-out kind: near-ties go to the
#: smooth prior, which never mottles the background (SSIM). Held-out paths are a biased judge: on
#: the gold STM calibration map DCT + TV scored 35 % below the spline on held-out paths and was
#: 2 dB worse on the image, while the grating's real wins score 70-75 % below. Set on the
#: calibration maps. A continuous trace is always judged this way (see :data:`SELECTIONS`).
SMOOTH_PREFERENCE = {"points": 0.95, "paths": 0.60, "trace": 0.95}

#: The selection rules of :func:`auto_reconstruct`; the first is the default.
#:
#: ``"evidence"``: calibrated evidence. Every candidate's held-out RMS is multiplied by its
#: measured bias (:func:`candidate_bias`); a non-smooth candidate has the evidence when that
#: corrected score is below the best smooth candidate's, it beats it by :data:`EVIDENCE_Z`
#: standard errors over the held-out groups, and its held-out structural similarity
#: (:func:`heldout_ssim`) is at least the smooth one's plus :data:`SSIM_MARGIN`; among those the
#: lowest raw held-out RMS wins, else the smooth candidate. The corrected scores are one-sided 90 %
#: bounds, for the test against the spline; the bias's median is 0.96-1.03 for every family, so
#: candidates are ranked among themselves by their raw scores (ranked by the bounds, plain DCT beat
#: the weighted DCT, whose raw score and held-out SSIM were both better, on the adaptive 5 %
#: μ-paths of the CS-20NG raster: 19.13 against 23.28 dB). A continuous trace (hold-out kind
#: ``"trace"``) keeps the preference rule: the calibration maps have no continuous paths to
#: calibrate its bias on.
#:
#: ``"preference"``: the fixed factors of :data:`SMOOTH_PREFERENCE` (the default before issue
#: 27: every reported case at or above biharmonic, mean μ-path gain +0.1 dB on the reported maps).
SELECTIONS = ("evidence", "preference")

#: How much the held-out score flatters each family against the thin-plate spline, per hold-out
#: kind: the factor ``b`` in ``corrected = held-out RMS x b``. Measured on the calibration maps
#: (SBS-PMMA, grid, gold STM, PTO; 256², μ-paths and random points at 10/15/20 %, the bench's
#: seeds; ``research/recon27/holdout_bias.py``) as ``b = (true_f / true_spline) / (held_f /
#: held_spline)``, the true errors over the unsampled pixels of the fits on the training
#: samples, and taken at its 90th percentile there (a one-sided 90 % bound: the median is
#: 0.96-1.03 for every family, i.e. the held-out score is not biased on the median, but it
#: scatters by ±10-40 % from case to case, most on paths). Smooth candidates: 1; blends: see
#: :func:`candidate_bias`.
HOLDOUT_BIAS = {
    "points": {"wbp": 1.08, "bp": 1.00, "bp-tv": 1.05, "hybrid": 1.06},
    "paths": {"wbp": 1.20, "bp": 1.08, "bp-tv": 1.26, "hybrid": 1.17},
}
# a trace held out in gap-long chunks is judged like points (its held-out samples lie as far from
# the training ones as the unsampled pixels do): the points' preference, smoothing and bias; not
# calibrated on the calibration maps (no continuous paths there)
HOLDOUT_BIAS["trace"] = HOLDOUT_BIAS["points"]


def candidate_bias(kind, name, params):
    """The factor a candidate's held-out RMS is multiplied by before it is compared (``corrected``).

    1 for the smooth candidates (``"tps"``: the reference); the family's :data:`HOLDOUT_BIAS`
    for the sparse ones and the hybrids; for a blend ``α x_sparse + (1 - α) x_smooth``,
    ``1 + α (b_sparse - 1)``: the bias grows with the sparse fit's share (on the calibration maps'
    μ-paths the 90th percentile of the measured bias was 1.02, 1.05, 1.09, 1.15 and 1.21 at α =
    0.1, 0.25, 0.5, 0.75 and 0.9, against this model's 1.02, 1.05, 1.10, 1.15 and 1.18;
    ``research/recon27/select_study.py``), so that a blend close to the spline is judged nearly
    as the spline is, not as harshly as the sparse fit.

    Examples
    --------
    >>> candidate_bias("paths", "tps", {}), candidate_bias("paths", "wbp", {"lam": 0.01})
    (1.0, 1.2)
    >>> round(candidate_bias("paths", "blend", {"alpha": 0.5, "sparse": "wbp"}), 3)
    1.1
    """
    if name == "tps":
        return 1.0
    bias = HOLDOUT_BIAS[kind]
    if name == "blend":
        return 1.0 + float(params["alpha"]) * (bias[params["sparse"]] - 1.0)
    return bias[name]


#: The chosen non-smooth candidate must also beat the best smooth one by this many standard
#: errors of the paired per-group difference of held-out squared errors (a held-out path, or
#: point, is one group): the one-standard-error rule, against a win by the luck of which paths
#: were held out. On the calibration maps 1 and 0 chose alike at the 90 % bias bound; 2 lost
#: 0.4 dB of μ-path gain there.
EVIDENCE_Z = 1.0

#: A non-smooth candidate chosen by evidence must have a held-out structural similarity
#: (:func:`heldout_ssim`) at least the best smooth candidate's plus this, per hold-out kind (None:
#: not checked; held-out single points have no windows). The held-out RMS does not see the
#: background mottle or the lost texture by which blends that gain 2-2.7 dB of PSNR lost 0.03-0.06
#: of SSIM on reported μ-path maps (issue 27); the held-out SSIM does. Set on the calibration maps
#: (``research/recon27/select_study.py``, 256² and 512², two hold-out seeds): without the guard a
#: blend lost 0.026-0.029 of SSIM on one μ-path case; with it at 0 and one bias for all blends one
#: lost 0.009 (its held-out SSIM had risen by 0.002); with :func:`candidate_bias`, 0 and 0.003 left
#: none, and the larger is kept.
SSIM_MARGIN = {"paths": 0.003, "points": None, "trace": None}

#: The weighted-DCT fit's held-out RMS below this fraction of the Laplacian spline's marks a
#: strongly sparse spectrum (gratings): then plain DCT ℓ1 is fitted and DCT + TV and the
#: thin-plate energy are not, otherwise those two are fitted and plain DCT is not. On the calibration maps the ratio was
#: 0.27-0.67 on the grating (where DCT + TV scored 0.95-1.46, never close) and on PTO at
#: 512² random 15 % (0.71; DCT + TV 2.2), >= 0.86 elsewhere except one μ-path case of the
#: gold STM map (0.70, where no sparse candidate passed the smooth preference of before); plain
#: DCT won no calibration case outside the grating's family, and in every strongly sparse
#: calibration case the thin-plate energy scored >= 0.96 of the spline (far from the
#: sparse fit, so it could not have changed the choice).
SPARSE_GATE = 0.75

#: FISTA iterations (over 8 continuation stages) of the held-out DCT paths, and ADMM
#: iterations of the DCT + TV fits (held out and refit, with :data:`ADMM_RHO_SCALE`), for
#: ``budget="fast"`` (``"full"``: the solvers' defaults, 150 and 200).
FAST_ITERS = {"dct": 80, "bp-tv": 30, "dct_refit": 120}

#: The refit of a DCT winner (or of a blend's or hybrid's DCT part) on all the samples, per hold-out
#: kind: ``(iterations, stages, λ0 factor)`` of a FISTA run warm-started from the held-out path's
#: earliest kept stage (:func:`.dct_bp._fit`'s ``x0``; its λ times the factor is the first stage's),
#: or None for the cold full continuation (``FAST_ITERS["dct_refit"]`` over 8 stages). Issue 27
#: (512² ``auto`` <= 1 s): the cold refit cost 0.29-0.31 s of 1.0-1.3 s. On the calibration maps
#: (256² and 512², 10/15/20 %, every case with a DCT refit) random points warm at (45, 3, 1) moved
#: by -0.001 to +0.026 dB and <= 0.0001 SSIM (the cold refit with 0.9 of its iterations lost
#: 0.07 dB). μ-paths stay cold: a held-out fit lacks whole paths, and warm starts lost on the grid
#: up to 1.9 dB at (45, 3, 1), 0.27 dB at (60, 4, 16) and, at (75, 5, 30), 0.03 dB at 512² but
#: 0.13 dB at 256². A trace stays cold too (not calibrated).
DCT_REFIT_WARM = {"points": (45, 3, 1.0), "paths": None, "trace": None}

#: ADMM penalties (ρ_u, ρ_d, ρ_c) of the DCT + TV fits for ``budget="fast"``, as multiples of λ
#: (:data:`._admm.RHO_SCALE`, doubled; the minimiser does not depend on them). Issue 27 (512²
#: ``auto`` <= 1 s): no fit is converged when its fixed count ends (the ADMM's image changes by
#: 2e-3 to 1e-2 per iteration at its 60th, and its held-out score by up to 13 % from the 50th to
#: the 60th), so a stopping rule saves nothing (``research/recon27/results/
#: auto_timing_convergence.md``). With the doubled penalties, 30 iterations leave the held-out
#: score 0.5-140 % (median 10 %) above that of 400 iterations, the defaults' 60 iterations 0.5-170 %
#: (median 5 %; 12 calibration cases at 512², ``research/recon27/auto_timing_rho_probe.py``). On the
#: calibration maps (256² and 512², μ-paths and random points at 10/15/20 %) no choice changed,
#: and the four cases whose image changed (DCT + TV blends) moved by -0.13 to +0.02 dB.
ADMM_RHO_SCALE = tuple(2.0 * k for k in tv.RHO_SCALE)


@dataclass(frozen=True)
class ReconResult:
    """A reconstruction and how it was chosen.

    Attributes
    ----------
    image : ndarray of float64
        The reconstructed heights, metres.
    method : str
        The chosen candidate: ``"tps"``, ``"wbp"``, ``"bp"``, ``"bp-tv"``, ``"blend"`` or
        ``"hybrid"`` (``"measured"`` for a complete raster).
    params : dict
        Its parameters (``smoothing`` and ``energy``; ``lam`` as a fraction of the height
        range; for a blend ``alpha`` and the two parts).
    holdout_rms_m : float
        RMS error of the chosen candidate on the held-out samples, metres (fitted without
        them).
    holdout_rel : float
        The same over the RMS of the held-out heights about their mean.
    candidates : list of dict
        Every candidate scored: ``name``, ``params``, ``holdout_rms_m`` (raw), ``bias`` (the
        family's :data:`HOLDOUT_BIAS`), ``corrected_rms_m`` (raw x bias: what the choice
        compares), ``evidence_z`` (standard errors by which it beats the best smooth candidate
        on the held-out groups; None for the smooth ones), ``holdout_ssim``
        (:func:`heldout_ssim`; None for held-out points: no windows), ``evidence`` (whether it passes the
        evidence rule; None for the smooth ones), ``reference`` (the best smooth candidate, the
        one the others are compared with) and ``chosen``.
    holdout : dict
        ``kind`` ("trace", "paths" or "points"), ``n_groups``, ``n_held`` samples, ``seed``,
        ``selection`` (the rule applied: a trace is always judged by ``"preference"``).
    operator : str
        The forward operator (``"bilinear"`` or ``"nearest"``).
    time_s : float
        Wall time of the whole selection and refit.
    uncertainty_m : ndarray of float64 or None
        Per-pixel posterior standard deviation, metres, for the methods that give one
        (``"gmrf"``), else None.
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
    uncertainty_m: np.ndarray = field(default=None, repr=False)

    def summary(self):
        """JSON-able dict of everything but the image and the uncertainty map (for reports)."""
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


#: Consecutive samples of a trace lie at most this far apart on both axes (pixels): neighbours,
#: or one pixel skipped where the trace crosses itself (a pixel visited before keeps its place).
TRACE_STEP_PX = 2.5


def is_trace(rows, cols):
    """Whether samples in acquisition order are one continuous trace (:data:`TRACE_CONNECTED`,
    :data:`TRACE_ROW_CHANGES`).

    Examples
    --------
    >>> import numpy as np
    >>> th = np.linspace(0, 20 * np.pi, 4000)                      # a spiral, pixel by pixel
    >>> r, c = 64 + th * np.sin(th), 64 + th * np.cos(th)
    >>> is_trace(r, c), is_trace(np.repeat(np.arange(0, 64, 8.0), 51), np.tile(np.arange(51.0), 8))
    (True, False)
    """
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    if r.size < 3:
        return False
    dr, dc = np.abs(np.diff(r)), np.abs(np.diff(c))
    near = np.maximum(dr, dc) <= TRACE_STEP_PX
    return bool(near.mean() >= TRACE_CONNECTED and (dr[near] >= 0.5).mean() >= TRACE_ROW_CHANGES)


def span_extent(mask):
    """The pixels between a mask's first and last True pixel along their row, or along their column.

    The extent of a path's samples, in one pass of numpy: the convex hull of a disc, a spiral,
    a rosette or parallel passes within a pixel or so.

    Examples
    --------
    >>> import numpy as np
    >>> m = np.zeros((5, 5), bool)
    >>> m[0, 1:4] = m[4, 1:4] = True                   # two passes 4 rows apart
    >>> span_extent(m).astype(int)
    array([[0, 1, 1, 1, 0],
           [0, 1, 1, 1, 0],
           [0, 1, 1, 1, 0],
           [0, 1, 1, 1, 0],
           [0, 1, 1, 1, 0]])
    """
    m = np.asarray(mask, bool)

    def spans(a):
        idx = np.arange(a.shape[1])
        lo = np.where(a.any(axis=1), np.argmax(a, axis=1), a.shape[1])
        hi = np.where(a.any(axis=1), a.shape[1] - 1 - np.argmax(a[:, ::-1], axis=1), -1)
        return (idx[None, :] >= lo[:, None]) & (idx[None, :] <= hi[:, None])
    return spans(m) | spans(m.T).T


def trace_chunks(rows, cols):
    """Cut a continuous trace into held-out groups about as long as its gaps are wide.

    The unsampled pixels inside the trace's extent (:func:`span_extent` of the sampled pixels) lie at
    a median distance ``d`` from the nearest sample; a chunk of ``L = 4 d`` pixels of trace
    length, held out, leaves its samples at distances spread over ``[0, L / 2]`` from the
    training ones along the trace (median ``d``), and no farther than the neighbouring pass
    across it: the held-out samples are as far from the data as the pixels to be filled (for
    passes ``p`` apart, ``L = p``). ``L`` is at least :data:`MIN_GROUP` and at most an eighth of
    the trace; a jump of more than :data:`TRACE_STEP_PX` starts a new chunk.

    Parameters
    ----------
    rows, cols : array_like, shape (n,)
        Sample positions (pixel units), in acquisition order.

    Returns
    -------
    labels : ndarray of int64
        Chunk per sample, 0, 1, ... in order.
    length_px : float
        ``L``.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 12 * 64)                      # a serpentine: 12 rows 5 px apart
    >>> r = 5.0 * (t // 64); c = np.where((t // 64) % 2 == 0, t % 64, 63 - t % 64).astype(float)
    >>> labels, L = trace_chunks(r, c)
    >>> bool(4 <= L <= 6), bool(labels.max() + 1 > 12 * 64 / 7)
    (True, True)
    """
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    ir, ic = np.rint(r - r.min()).astype(np.int64), np.rint(c - c.min()).astype(np.int64)
    mask = np.zeros((ir.max() + 1, ic.max() + 1), bool)
    mask[ir, ic] = True
    gaps = span_extent(mask) & ~mask
    d = float(np.median(ndimage.distance_transform_edt(~mask)[gaps])) if gaps.any() else 1.0
    step = np.hypot(np.diff(r), np.diff(c))
    length = float(np.clip(4.0 * d, MIN_GROUP, max(MIN_GROUP, step.sum() / 8)))
    jump = np.maximum(np.abs(np.diff(r)), np.abs(np.diff(c))) > TRACE_STEP_PX
    s = np.concatenate([[0.0], np.cumsum(np.where(jump, 0.0, step))])
    cut = (np.floor(s[1:] / length) != np.floor(s[:-1] / length)) | jump
    return np.concatenate([[0], np.cumsum(cut)]).astype(np.int64), length


def holdout_split(rows, cols, fraction=HOLDOUT_FRACTION, seed=0):
    """Choose the held-out samples: whole paths for path data, points otherwise.

    A continuous trace (:func:`is_trace`) is held out in chunks as long as its gaps are
    wide (:func:`trace_chunks`; kind ``"trace"``). Otherwise data are path data when at least
    half the samples lie in runs of ``MIN_GROUP`` or more (:func:`sample_groups`); then whole
    runs are held out (short runs of path data, e.g. single points among paths, are held out
    like runs). The choice depends only on the positions, ``fraction`` and ``seed``.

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
        ``kind`` (``"trace"``, ``"paths"`` or ``"points"``), ``n_groups``, ``n_held``,
        ``seed``; a trace adds ``chunk_px``.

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
    if is_trace(rows, cols):
        chunks, length = trace_chunks(rows, cols)
        m = int(chunks.max()) + 1
        if m >= 8:
            pick = np.zeros(m, bool)
            pick[np.random.default_rng(seed).choice(m, max(1, int(round(fraction * m))), replace=False)] = True
            held = pick[chunks]
            return held, {"kind": "trace", "n_groups": m, "n_held": int(held.sum()), "seed": int(seed),
                          "chunk_px": length}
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


#: Window (consecutive held-out samples of one held-out group) of the held-out structural
#: similarity (:func:`heldout_ssim`): the bench's SSIM window (7 px).
SSIM_WINDOW = 7


def heldout_ssim(predicted, measured, groups, win=SSIM_WINDOW):
    """Mean 1-D structural similarity of a prediction along held-out paths.

    SSIM (the bench's constants ``K1 = 0.01``, ``K2 = 0.03``, uniform windows, the measured
    heights' range as the data range) over every window of ``win`` consecutive held-out samples
    that lie in one group (a held-out μ-path or chunk): the held-out view of the image's SSIM,
    which sees the background mottle and the lost texture a held-out RMS does not (issue 27: on
    the calibration maps' μ-paths its difference between two candidates correlates at 0.97 with
    the difference of their true SSIM).

    Parameters
    ----------
    predicted, measured : array_like, shape (n,)
        The candidate's prediction at the held-out samples and their measured heights, in order
        along the paths.
    groups : array_like of int, shape (n,)
        Held-out group per sample (consecutive samples of a group are neighbours).
    win : int

    Returns
    -------
    float
        The mean over the windows, or NaN when there are none (single held-out points).

    Examples
    --------
    >>> import numpy as np
    >>> v = np.sin(np.arange(40) / 3.0)
    >>> g = np.repeat([0, 1], 20)
    >>> heldout_ssim(v, v, g), round(heldout_ssim(np.zeros(40), v, g), 3) < 0.1
    (1.0, True)
    >>> bool(np.isnan(heldout_ssim(v, v, np.arange(40))))
    True
    """
    p = np.asarray(predicted, np.float64)
    v = np.asarray(measured, np.float64)
    g = np.asarray(groups)
    if v.size < win:
        return float("nan")
    ok = g[win - 1:] == g[:1 - win]
    if not ok.any():
        return float("nan")
    k = np.ones(win) / win

    def mean(a):
        return np.convolve(a, k, "valid")
    mp, mv = mean(p), mean(v)
    vp, vv, cpv = mean(p * p) - mp * mp, mean(v * v) - mv * mv, mean(p * v) - mp * mv
    rng = float(v.max() - v.min())
    c1, c2 = (0.01 * rng) ** 2, (0.03 * rng) ** 2
    ssim = ((2 * mp * mv + c1) * (2 * cpv + c2)) / ((mp * mp + mv * mv + c1) * (vp + vv + c2))
    return float(np.mean(ssim[ok]))


def _heldout_errors(test, groups, x):
    """A candidate's held-out RMS, its mean squared error per held-out group (path or point) and
    its held-out structural similarity (:func:`heldout_ssim`), from one application of the
    forward operator."""
    p = test.forward(x)
    r2 = (p - test.values) ** 2
    return (float(np.sqrt(np.mean(r2))), np.bincount(groups, r2) / np.bincount(groups),
            heldout_ssim(p, test.values, groups))


def _evidence_z(ref_groups, cand_groups):
    """Standard errors by which a candidate's per-group held-out errors beat the reference's."""
    d = np.asarray(ref_groups) - np.asarray(cand_groups)
    if d.size < 2:
        return 0.0
    se = d.std(ddof=1) / np.sqrt(d.size)
    return float(d.mean() / se) if se > 0 else (np.inf if d.mean() > 0 else 0.0)


#: Candidate families :func:`auto_reconstruct` can try besides the smooth priors.
CANDIDATES = ("tps", "wbp", "bp", "bp-tv")

#: The families tried when none are named (all of them: DCT + TV is the only prior that
#: beats biharmonic on both PSNR and SSIM on step-like maps, e.g. squares and holes).
DEFAULT_CANDIDATES = CANDIDATES


def _smooth_fit(op, pr, x0, tol, cache=None):
    """A smooth candidate on ``op``: ``(raw fit, candidate image)`` (the Laplacian one clipped)."""
    x = thin_plate._fit(op, smoothing=pr["smoothing"], energy=pr["energy"], tol=tol, x0=x0,
                        cache=cache)
    return x, (np.clip(x, op.values.min(), op.values.max()) if pr.get("clip") else x)


def auto_reconstruct(values, rows, cols, shape, *, operator="bilinear", seed=0,
                     holdout_fraction=HOLDOUT_FRACTION, noise_m=None, budget="fast",
                     candidates=DEFAULT_CANDIDATES, selection=SELECTIONS[0]):
    """Reconstruct with the prior and weight chosen on held-out samples.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights, metres.
    rows, cols : array_like, shape (n,)
        Where they were measured, pixel units (fractional allowed), in acquisition order
        (paths are recognised as runs of consecutive samples along a row, a continuous trace as
        one long run of neighbouring samples: :func:`holdout_split`).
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
        ``"fast"``: the held-out fits run shortened solvers (:data:`FAST_ITERS`; the refit
        of a DCT winner too); ``"full"``: every fit runs the solvers' defaults.
    candidates : sequence of str
        Families to try besides the smooth priors (always tried): ``"wbp"``, ``"bp"``,
        ``"bp-tv"`` (default :data:`DEFAULT_CANDIDATES`: all; ``"tps"`` is accepted and
        means the smooth priors).
    selection : {"evidence", "preference"}
        How the winner is chosen (:data:`SELECTIONS`): calibrated evidence (default: the held-out
        RMS x the candidate's measured bias, the one-standard-error rule and the held-out
        structural similarity; a continuous trace falls back to the preference), or the fixed
        smooth preference. Both report every candidate's raw and corrected score.

    Returns
    -------
    ReconResult

    Raises
    ------
    ValueError
        Bad samples (see :func:`afmscan.recon.offgrid.sample_operator`), fewer than 8
        samples, or a bad ``holdout_fraction`` / ``budget`` / candidate name.
    """
    t0 = time.perf_counter()
    if budget not in ("fast", "full"):
        raise InputError(f"budget must be 'fast' or 'full', got {budget!r}")
    if selection not in SELECTIONS:
        raise InputError(f"unknown auto selection {selection!r}; use {', '.join(SELECTIONS)}")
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
    kind = hinfo["kind"]
    fast = budget == "fast"
    its = FAST_ITERS if fast else {"dct": 150, "bp-tv": 200, "dct_refit": 150}
    rho_scale = ADMM_RHO_SCALE if fast else tv.RHO_SCALE
    cands = {}

    if kind == "trace":
        groups = np.unique(trace_chunks(op.rows, op.cols)[0][held], return_inverse=True)[1].reshape(-1)
    else:
        groups = sample_groups(test.rows, test.cols)
    per_group, ssim_ho = {}, {}

    def add(name, params, x, raw=None):
        key = (name, tuple(sorted((k, str(v)) for k, v in params.items())))
        rms, per_group[key], ssim_ho[key] = _heldout_errors(test, groups, x)
        cands[key] = (name, params, x, rms, x if raw is None else raw)

    # the clipped Laplacian spline (scikit-image's biharmonic): the reference of every gate
    cache = {}
    lap_pr = {"smoothing": thin_plate.SMOOTHING, "energy": "laplacian", "clip": True}
    raw, x = _smooth_fit(train, lap_pr, None, TRAIN_TOL, cache)
    add("tps", lap_pr, x, raw)
    lap = cands[next(iter(cands))]

    # sparse priors: DCT l1 continuation paths (a run stops when the held-out error rises)
    def on_stage_for(name):
        best = {"err": np.inf}

        def on_stage(lam, x):
            add(name, {"lam": lam}, x)
            e = cands[(name, (("lam", str(lam)),))][3]
            worse = e > best["err"]
            best["err"] = min(best["err"], e)
            return worse
        return on_stage

    def dct_path(name):
        dct_bp._fit(train, noise_m=noise_m, weights="frequency" if name == "wbp" else "uniform",
                    n_iter=its["dct"], n_stages=8, keep_stages=3, callback=on_stage_for(name))

    def best_of(name):
        return min((c for c in cands.values() if c[0] == name), key=lambda c: c[3], default=None)

    if "wbp" in candidates or "bp-tv" in candidates:
        dct_path("wbp")
    w_best = best_of("wbp")
    # a strongly sparse spectrum (the weighted DCT already beats the spline clearly): plain
    # DCT is worth a run, DCT + TV and the thin-plate energy are not; otherwise the reverse
    strongly_sparse = w_best is not None and w_best[3] < SPARSE_GATE * lap[3]
    if not strongly_sparse:
        # the thin-plate-energy chain (planes exact), each fit warm-starting the next
        x_prev = lap[4]
        for s in TPS_SMOOTHING[kind]:
            pr = {"smoothing": s, "energy": "thin-plate"}
            raw, x = _smooth_fit(train, pr, x_prev, TRAIN_TOL, cache)
            add("tps", pr, x, raw)
            x_prev = raw
    smooth = min((c for c in cands.values() if c[0] == "tps"), key=lambda c: c[3])
    if smooth is not lap and smooth[3] > ENERGY_PREFERENCE * lap[3]:
        smooth = lap
    if "bp-tv" in candidates and not strongly_sparse:
        add("bp-tv", {"lam": None, "tv_ratio": tv.TV_RATIO},
            tv._fit(train, mode="isotropic", noise_m=noise_m, lam_dct_on=True,
                    n_iter=its["bp-tv"], x0=w_best[2], rho_scale=rho_scale))
    if "bp" in candidates and (strongly_sparse or w_best is None):
        dct_path("bp")
    if "wbp" not in candidates:
        cands = {k: v for k, v in cands.items() if v[0] != "wbp"}

    # blends and hybrids of the best sparse and the best smooth fit
    sparse = min((c for c in cands.values() if c[0] != "tps"), key=lambda c: c[3], default=None)
    if sparse is not None:
        mix = {"sparse": sparse[0], "sparse_params": sparse[1], "smooth_params": smooth[1]}
        for a in BLEND_WEIGHTS:
            rms, per_group[("blend", a)], ssim_ho[("blend", a)] = _heldout_errors(
                test, groups, a * sparse[2] + (1 - a) * smooth[2])
            cands[("blend", a)] = ("blend", {"alpha": a, **mix}, None, rms, None)
        for tau in HYBRID_THRESHOLDS:
            rms, per_group[("hybrid", tau)], ssim_ho[("hybrid", tau)] = _heldout_errors(
                test, groups, _hybrid(sparse[2], smooth[2], tau))
            cands[("hybrid", tau)] = ("hybrid", {"tau": tau, **mix}, None, rms, None)
    # every candidate's score corrected by its measured bias (reported in both selections)
    corrected = {k: c[3] * candidate_bias(kind, c[0], c[1]) for k, c in cands.items()}
    smooth_key = next(k for k, c in cands.items() if c is smooth)
    z_of = {k: (_evidence_z(per_group[smooth_key], per_group[k]) if c[0] != "tps" else None)
            for k, c in cands.items()}
    margin = SSIM_MARGIN.get(kind)

    def has_evidence(k):
        """Beats the best smooth candidate on the corrected score, by EVIDENCE_Z standard errors,
        and does not lose held-out structural similarity to it."""
        if cands[k][0] == "tps" or not corrected[k] < smooth[3] or not z_of[k] > EVIDENCE_Z:
            return False
        s0, s1 = ssim_ho[smooth_key], ssim_ho[k]
        return margin is None or np.isnan(s0) or np.isnan(s1) or s1 >= s0 + margin

    evidence = {k: (has_evidence(k) if c[0] != "tps" else None) for k, c in cands.items()}
    rule = selection if not (selection == "evidence" and kind == "trace") else "preference"
    if rule == "evidence":
        # the lowest raw score among the candidates with the evidence (the corrected scores are
        # bounds for the test against the spline, not estimates to rank by), else the smooth one
        best_key = min((k for k in cands if evidence[k]), key=lambda k: cands[k][3], default=smooth_key)
    else:
        # the lowest raw score, a non-smooth one only if it beats the smooth one by the fixed factor
        best_key = min(cands, key=lambda k: cands[k][3])
        if cands[best_key][0] == "tps" or cands[best_key][3] > SMOOTH_PREFERENCE[kind] * smooth[3]:
            best_key = smooth_key
    name, params, _, err, _ = cands[best_key]

    def refit(nm, pr, cand):
        if nm == "tps":
            return _smooth_fit(op, pr, cand[4], thin_plate.TOL)[1]
        if nm in ("wbp", "bp"):
            # a warm start from the held-out fit's final stage lost up to 4 dB on a grating (its
            # sparse coefficients need the continuation): from its earliest kept stage with a
            # continuation from above it, or cold with the full continuation
            wts = "frequency" if nm == "wbp" else "uniform"
            warm = DCT_REFIT_WARM.get(kind) if fast else None
            if warm is not None:
                # warm from the held-out path's earliest kept stage, a short continuation from
                # above its λ (see DCT_REFIT_WARM)
                n_it, n_st, up = warm
                first = max((c for c in cands.values() if c[0] == nm and c[2] is not None),
                            key=lambda c: c[1]["lam"])
                return dct_bp._fit(op, lam=pr["lam"], weights=wts, n_iter=n_it, n_stages=n_st,
                                   x0=first[2], lam0=first[1]["lam"] * up)
            return dct_bp._fit(op, lam=pr["lam"], weights=wts, n_iter=its["dct_refit"], n_stages=8)
        return tv._fit(op, mode="isotropic", noise_m=noise_m, lam_dct_on=True,
                       n_iter=its["bp-tv"], x0=cand[2], rho_scale=rho_scale)

    if name in ("blend", "hybrid"):
        xs = refit(sparse[0], sparse[1], sparse)
        xt = refit("tps", smooth[1], smooth)
        image = (params["alpha"] * xs + (1 - params["alpha"]) * xt if name == "blend"
                 else _hybrid(xs, xt, params["tau"]))
    else:
        image = refit(name, params, next(c for c in cands.values()
                                         if c[0] == name and c[1] == params))
    spread = float(np.sqrt(np.mean((test.values - test.values.mean()) ** 2)))
    table = [{"name": c[0], "params": c[1], "holdout_rms_m": c[3], "corrected_rms_m": corrected[k],
              "bias": corrected[k] / c[3] if c[3] > 0 else 1.0,
              "evidence_z": z_of[k],
              "holdout_ssim": None if np.isnan(ssim_ho[k]) else ssim_ho[k],
              "evidence": evidence[k],
              "reference": k == smooth_key, "chosen": k == best_key} for k, c in cands.items()]
    return ReconResult(image, name, params, err, err / spread if spread > 0 else float("nan"),
                       table, {**hinfo, "selection": rule}, operator, time.perf_counter() - t0)
