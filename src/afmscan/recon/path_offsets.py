"""Per-path height offsets and slopes, estimated from the data and removed before the reconstruction.

Real μ-path data carry a height error per path: an offset (z drift and piezo creep between
engagements) and a slope along the path (creep after the engagement; the instrument model's
``path_slope`` and engage transients, :mod:`afmscan.sim.z_errors`). Non-raster AFM drift
correction estimates such errors from where paths cross or pass close (Meyer et al.,
Ultramicroscopy 137, 2014); μ-paths run along rows and never cross, so here the evidence is
where they pass close. Model, for sample ``k`` of path ``p``::

    v_k = z(r_k, c_k) + a_p + b_p s_k + noise,

``s_k`` the arc length along the path (pixels, in acquisition order) about the path's mean
position, so that ``a_p`` is the path's mean-level error (metres) and ``b_p`` its slope (metres
per pixel). Three estimators (:func:`correct_path_offsets`'s ``estimator``):

``"joint"`` (default; any paths)
    The posterior mean of a Gaussian model of image and errors together: the image with the
    thin-plate prior (its weight chosen by held-out paths, :func:`_select_smoothing`, from
    :data:`JOINT_SMOOTHING`; fixed at that above :data:`JOINT_MAX_SIDE`), offsets and slopes with Gaussian priors whose
    variances the pairwise estimator's median match fits (below: zero for offset-free data, and
    then nothing is corrected), the samples' misfit variance re-estimated from the corrected
    samples (:data:`JOINT_SOLVES`). One sparse linear system in image and ``θ`` together, factorised
    directly (nested dissection, ``θ`` last); images wider than :data:`JOINT_MAX_SIDE` are solved on a
    grid coarsened by an integer factor. Unlike the pairs, every path is tied to every other through
    the surface, not only to those within ``max_gap_px`` rows (at 10 % the paths fall into 7-8 groups
    that no pair links). The factor is single precision (:data:`JOINT_FACTOR_DTYPE`: 0.8 s at 256² on
    one core against 1.2 s in double) and conjugate gradients preconditioned by it reach the solve's
    tolerance. The weight's selection (which the gate then reuses) costs 3-5 refits, one factorisation
    and one reconstruction each: a whole estimate took 5-8 s CPU at 256² on PTO and gold (8.0-8.9 s in
    double precision) and 3.9-4.7 s at 512² (coarsened, no selection; 5.2-5.7 s before), one thread on a
    shared 2-core machine.
``"pairs"`` (paths along rows; :mod:`afmscan.recon.path_pairs`)
    Every two paths at most ``max_gap_px`` rows apart whose columns overlap give one equation per
    unknown: the mean (and the slope) of their height difference over the overlap is
    ``a_p - a_q`` (``± b_p ∓ b_q``) plus what the surface changes over the gap. That surface share
    is measured on the data themselves: the same statistics of differences *along* each path at the
    same lag and window length (offsets cancel within a path; the surface is assumed to vary alike
    along and across rows). Generalised least squares with those variances, Huber-reweighted
    (pairs across a step of the surface), and a Gaussian prior on the offsets whose variance is
    fitted by matching the median of the standardised differences: offset-free data give a zero
    prior and no correction. The priors' variances from the slope and then the offset equations, then
    offsets and slopes solved together. Under a second at 256², no image solve.
``"spline"`` (any paths)
    Jointly with a thin-plate image: minimise ``||A x + B θ - v||² + λ E(x)`` (``E`` the thin-plate
    energy, :func:`afmscan.recon.thin_plate.thin_plate` with ``energy="thin-plate"``, small ``λ``).
    Eliminating ``x`` leaves ``(v - Bθ)ᵀ M (v - Bθ)``, ``M = I - A S`` (``S`` the spline fit),
    solved by preconditioned conjugate gradients (``n_outer`` iterations, one spline fit each).
    Stopping early regularises (offsets varying smoothly from path to path are indistinguishable
    from the surface and come last); ``offset_sd_m`` adds an explicit prior. Better on smooth
    surfaces; 5-15 s at 256² (20 iterations) and it fits more of the surface as offsets on textured maps.

The image is then reconstructed from the corrected samples by any method
(:func:`afmscan.recon.api.reconstruct`).

Why not the plain alternation (reconstruct, fit each path's residual, repeat)? ``"joint"`` solves
the same objective in one step (with the priors that make it well posed). The alternation is block
coordinate descent on the spline objective and stalls: an interpolating reconstruction reproduces
the samples, so the residual at the samples is zero. Residuals against reconstructions without the
path (fold hold-out) diverged in a prototype (thin-plate predictions weight neighbours' offsets
above 1).

**Gauge.** A common offset of every path, an offset proportional to the path's row and a common
slope along rows are planes, which neither the thin-plate energy nor a plane-levelled image can
tell from a tilted surface (and pair differences do not see a common offset at all). They are fixed
by asking that the corrections ``B θ`` contain no plane (least squares over the samples): for
equal-length μ-paths the offsets then have mean zero and no trend with the row, and the slopes
mean zero.

**Evidence gate** (``gate=True``, the default): a quarter of the paths are held out, the
corrections re-estimated from the rest (``"pairs"`` and ``"joint"``: cross-fitted, the joint one
without the held-out samples and with the full data's ridge; ``"spline"``: the full-data
estimate, biased towards keeping it), and the correction is kept only if the held-out paths'
shape (each one's own offset and slope removed) is predicted better from the corrected training
paths (:data:`GATE_RATIO`); otherwise the samples are returned as measured.

This is distinct from the instrument protocol's per-path referencing
(:func:`afmscan.recon.reference_level.reference_mupaths`, ``afmscan image --path-reference``):
that sets each path's own maximum to zero after a creep detrend, the seed authors' processing for
their flat-topped specimens, and uses no neighbouring path; this estimates offsets and slopes
from the surface's continuity between paths (``afmscan image`` applies the referencing first).
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.sparse.linalg import splu

from .._shared.errors import InputError
from .auto import MIN_GROUP, holdout_split, sample_groups
from .methods import reconstruct_method as reconstruct
from .offgrid import sample_operator
from .gmrf import _dissection
from .path_pairs import MAX_GAP_PX, _pairwise
from .thin_plate import _diff_matrices, _thin_plate_matrix
from scipy import sparse
from scipy.ndimage import map_coordinates, maximum_filter

__all__ = ["PathOffsetResult", "correct_path_offsets", "path_design", "MIN_PATH_SAMPLES", "N_OUTER",
           "SMOOTHING", "GATE_RATIO", "ESTIMATORS", "DEFAULT_ESTIMATOR", "MAX_GAP_PX", "JOINT_SMOOTHING",
           "JOINT_MAX_SIDE", "JOINT_SOLVES", "JOINT_RIDGE0",
           "JOINT_SMOOTHING_BOUNDS", "JOINT_SMOOTHING_STEP", "JOINT_RIDGE_POWER"]

#: The estimators of :func:`correct_path_offsets` (module docstring).
ESTIMATORS = ("joint", "pairs", "spline")

#: The estimator used when none is named.
DEFAULT_ESTIMATOR = "joint"

#: Fewest samples a path must have to get an offset and a slope of its own.
MIN_PATH_SAMPLES = MIN_GROUP

#: Conjugate-gradient iterations (one thin-plate fit each) by default: on the real maps at 256²
#: 20 iterations found the path-to-path offsets; 60-150 fitted more of the surface as offsets
#: (the no-offset harm grew from -1.3 to -6.9 dB on PTO) for no better recovery.
N_OUTER = 20

#: Smoothing of the estimator's thin-plate fits (:func:`afmscan.recon.thin_plate.thin_plate`'s
#: ``smoothing``): the interpolating limit (1 and 0.01 gave the same offsets to 10 %).
SMOOTHING = 0.01

#: With ``gate=True`` the correction is kept when the held-out paths' detrended RMS error with
#: it is below this fraction of the error without it.
GATE_RATIO = 0.98

_tp = importlib.import_module(".thin_plate", __package__)


@dataclass(frozen=True)
class PathOffsetResult:
    """What :func:`correct_path_offsets` estimated.

    Attributes
    ----------
    values_m : ndarray, shape (n,)
        The corrected heights (the measured ones minus each path's offset and slope).
    image : ndarray
        The reconstruction from the corrected heights, metres.
    offsets_m : ndarray, shape (n_paths,)
        Each path's mean-level error, metres (0 for paths left uncorrected).
    slopes_m_per_px : ndarray, shape (n_paths,)
        Each path's slope along its arc length in acquisition order, metres per pixel.
    path_id : ndarray of int64, shape (n,)
        The path of each sample, 0 .. n_paths - 1.
    recon : ReconResult
        The final reconstruction's result (method, parameters, ...).
    diagnostics : dict
        ``n_paths``, ``n_corrected``, ``n_iter``, ``rel_residual`` (of the reduced system; None for
        ``"pairs"``, which also reports ``n_pairs``, ``n_paired_paths`` and the fitted prior sds; ``"joint"``
        reports those and ``coarsen``, ``n_solves`` (= ``n_iter``), ``n_cg``, ``sigma_m`` (the fitted misfit
        sd) and ``offset_ridge``),
        ``offset_rms_m``, ``slope_rms_m_per_px``, ``applied`` (False when the gate rejected the
        correction), ``gate`` (held-out scores with and without), ``time_s`` (wall) and ``cpu_s`` (the
        process's CPU time: one core's work with one thread).
    """

    values_m: np.ndarray = field(repr=False)
    image: np.ndarray = field(repr=False)
    offsets_m: np.ndarray = field(repr=False)
    slopes_m_per_px: np.ndarray = field(repr=False)
    path_id: np.ndarray = field(repr=False)
    recon: object = field(repr=False)
    diagnostics: dict

    def summary(self):
        """JSON-able dict: the diagnostics."""
        return dict(self.diagnostics)


def _labels(path_id, rows, cols, min_samples):
    """``(path label per sample 0..P-1, corrected-path mask over labels)``."""
    n = rows.size
    if path_id is None:
        g = sample_groups(rows, cols)
        ok = np.bincount(g) >= min_samples
        if ok.sum() < 2:
            raise InputError(f"path offsets need at least 2 paths of >= {min_samples} samples along a row, "
                             f"found {int(ok.sum())}")
        return g, ok
    pid = np.asarray(path_id)
    if pid.shape != (n,):
        raise InputError(f"path_id must have one entry per sample ({n}), got shape {pid.shape}")
    if pid.size and not np.issubdtype(pid.dtype, np.integer):
        raise InputError("path_id must be integers")
    _, g = np.unique(pid, return_inverse=True)
    g = g.reshape(-1).astype(np.int64)
    cnt = np.bincount(g)
    if cnt.size < 2:
        raise InputError(f"path offsets need at least 2 paths, path_id names {cnt.size}")
    if cnt.min() < min_samples:
        raise InputError(f"every path needs at least {min_samples} samples (min_path_samples), "
                         f"path {int(np.unique(pid)[np.argmin(cnt)])} has {int(cnt.min())}")
    return g, np.ones(cnt.size, bool)


def path_design(rows, cols, path_id):
    """Centred arc length of every sample along its path, pixels.

    Parameters
    ----------
    rows, cols : array_like, shape (n,)
        Positions, pixels, in acquisition order.
    path_id : array_like of int, shape (n,)
        Path labels 0 .. P - 1 (a path's samples in acquisition order, not necessarily
        contiguous in the list).

    Returns
    -------
    ndarray, shape (n,)
        Distance travelled along the path since its first sample, minus the path's mean of it.

    Examples
    --------
    >>> path_design([0, 0, 0, 5, 5], [1, 2, 3, 9, 8], [0, 0, 0, 1, 1]).tolist()
    [-1.0, 0.0, 1.0, -0.5, 0.5]
    """
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    g = np.asarray(path_id, np.int64)
    P = int(g.max()) + 1 if g.size else 0
    s = np.zeros(g.size)
    for p_idx in np.split(np.argsort(g, kind="stable"), np.cumsum(np.bincount(g, minlength=P))[:-1]):
        if p_idx.size > 1:
            step = np.hypot(np.diff(r[p_idx]), np.diff(c[p_idx]))
            s[p_idx] = np.concatenate([[0.0], np.cumsum(step)])
        if p_idx.size:
            s[p_idx] -= s[p_idx].mean()
    return s


class _Reduced:
    """The reduced problem in θ = (offsets, slopes) of the corrected paths."""

    def __init__(self, values, rows, cols, shape, g, ok, smoothing, operator):
        self.g, self.ok = g, ok
        self.P = ok.size
        self.s = path_design(rows, cols, g)
        self.w = ok[g].astype(np.float64)               # samples of corrected paths
        self.cnt = np.bincount(g, self.w, self.P)
        self.ss = np.bincount(g, self.w * self.s * self.s, self.P)
        self.op = sample_operator(values, rows, cols, shape, operator)
        self.merged = self.op.n != values.size
        self.rows, self.cols, self.shape, self.operator = rows, cols, shape, operator
        self.smoothing = smoothing
        self.cache = {}
        self.n_fits = 0

    def B(self, th):
        a, b = th[:self.P], th[self.P:]
        return (a[self.g] + b[self.g] * self.s) * self.w

    def Bt(self, r):
        rw = r * self.w
        return np.concatenate([np.bincount(self.g, rw, self.P), np.bincount(self.g, rw * self.s, self.P)])

    def M(self, d):
        """``d - A S d``: the spline fit's residual at the samples (one thin-plate fit)."""
        self.n_fits += 1
        if self.merged:
            op = sample_operator(d, self.rows, self.cols, self.shape, self.operator)
            x = _tp._fit(op, smoothing=self.smoothing, energy="thin-plate", tol=1e-6)

            return d - map_coordinates(x, [self.rows, self.cols], order=1, mode="nearest")
        x = _tp._fit(replace(self.op, values=d), smoothing=self.smoothing, energy="thin-plate",
                     tol=1e-6, cache=self.cache)
        return d - self.op.forward(x)

    def diag(self):
        return np.concatenate([self.cnt, self.ss])

    def gauge(self, th):
        """θ minus the plane part of its corrections (``B θ`` with no least-squares plane)."""
        c = self.B(th)
        X = np.column_stack([np.ones_like(c), self.rows, self.cols]) * self.w[:, None]
        coef = np.linalg.lstsq(X, c, rcond=None)[0]
        plane = X @ coef
        return th - _ls_theta(self, plane)


def _ls_theta(red, d):
    """Per-path least-squares offset and slope of ``d``."""
    t = red.Bt(d)
    dg = red.diag()
    return np.where(dg > 0, t / np.where(dg > 0, dg, 1.0), 0.0)


def _pcg(red, v, n_outer, tol, ridge, active):
    rhs = red.Bt(red.M(v))
    dg = red.diag()
    pre = np.where(active & (dg > 0), 1.0 / (np.where(dg > 0, dg, 1.0) + ridge), 0.0)
    th = np.zeros(2 * red.P)
    r = rhs.copy()
    z = pre * r
    p = z.copy()
    rz = float(r @ z)
    r0 = np.sqrt(rz) if rz > 0 else 1.0
    it, rel = 0, 0.0 if rz <= 0 else 1.0
    while it < n_outer and rel > tol:
        Ap = red.Bt(red.M(red.B(p))) + ridge * p
        pAp = float(p @ Ap)
        if not pAp > 0:
            break
        al = rz / pAp
        th += al * p
        r -= al * Ap
        z = pre * r
        rzn = float(r @ z)
        it += 1
        rel = np.sqrt(max(rzn, 0.0)) / r0
        p = z + (rzn / rz) * p
        rz = rzn
    return th, it, float(rel)



# ------------------------------------------------------------------ joint estimator (image and offsets)

#: Thin-plate weight of the joint estimator, relative to the mean sample weight per pixel (as
#: :data:`afmscan.recon.thin_plate.SMOOTHING`): on PTO and gold at 256² (2 nm offsets) 0.1 recovered
#: 63-65 % against 44-49 % at 0.01 and 1; a spline that need not pass through every sample lets the
#: paths' own shape misfit take some of the offsets' place.
JOINT_SMOOTHING = 0.1

#: Largest grid side of the joint solve: larger images are solved on a grid coarsened by an integer
#: factor to at most this side (a direct sparse factorisation; at 256² PTO and gold lost 8-9 points
#: of recovery at a factor 2, so it is used only where the full grid would be slow).
JOINT_MAX_SIDE = 256

#: Solves of the joint estimator: the first with a data-misfit variance from the measured samples,
#: each further one with the variance re-estimated from the corrected samples (it settled after
#: one update on the real maps).
JOINT_SOLVES = 2

#: The first solve's offset ridge ``σ²/σ_a²`` (dimensionless: the data term has unit weight), a
#: first guess replaced by the fitted ratio in the later solves (on the real maps the fitted ones were
#: 3e-6 to 8e-3, and one update from 1e-3 came within 10 % of the fixed point in 5 of 6 cases).
JOINT_RIDGE0 = 1e-3

#: The joint estimator's thin-plate weights the held-out selection (``joint_smoothing="cv"``) walks over:
#: from :data:`JOINT_SMOOTHING` by factors of :data:`JOINT_SMOOTHING_STEP` up or down while the held-out
#: paths' detrended error falls, within these bounds. The weight that estimates the offsets best differs
#: by three decades between maps (at 256², 10 %: PTO 0.01-0.1, gold 10, a near-flat map 100 or more), and
#: neither the thin-plate model's marginal likelihood (it chose 0.1, 0.01 and 1 there) nor the same
#: hold-out on a grid coarsened by 2 (it chose 10 on PTO) ranked the weights as the offsets' errors do.
JOINT_SMOOTHING_BOUNDS = (1e-3, 1e3)

#: Ratio between the weights the selection tries.
JOINT_SMOOTHING_STEP = 10.0

#: The selection's first guess of a weight's ``σ²/σ_a²`` is its neighbour's fitted one times the weights'
#: ratio to this power (the misfit variance grew 2-9-fold per decade of weight on PTO and gold at 256²).
JOINT_RIDGE_POWER = 0.7


#: Precision of the joint solve's sparse factor: single precision factorises in about two thirds of the
#: time of double (1.2 s at 256² on one core), and the conjugate gradients it preconditions reach the same
#: tolerance (:func:`_solve_joint`).
JOINT_FACTOR_DTYPE = np.float32

#: Tolerance of the joint solve's conjugate gradients (preconditioned residual against the right-hand
#: side's). With the single-precision factor the selection's held-out scores move by up to 1e-3 of
#: themselves (PTO at 256², weight 0.01, an ill-conditioned system), which flips near-ties of the walk
#: (PTO seed 0: 0.1 instead of 0.001, scores within 0.3 %); 1e-7 restores the double-precision choice
#: but its extra iterations cost more than single precision saves (9.4 s CPU against 8.5 s in double).
JOINT_CG_TOL = 1e-5

#: The joint estimator's edge-aware reweighting (:func:`_joint`'s ``n_irls``, ``edge_k``, ``edge_floor``,
#: ``edge_mode``); empty: the plain thin-plate prior.
JOINT_EDGE = {}

#: Most conjugate-gradient iterations of an edge-aware reweighting's solve (preconditioned by the unweighted
#: system's factor).
JOINT_MAX_CG = 200


def _bilinear_matrix(r, c, h, w):
    """Sparse ``(n, h w)`` bilinear interpolation at fractional pixel positions (clipped to the grid)."""

    r = np.clip(np.asarray(r, float), 0, h - 1)
    c = np.clip(np.asarray(c, float), 0, w - 1)
    r0 = np.minimum(np.floor(r).astype(np.int64), max(h - 2, 0))
    c0 = np.minimum(np.floor(c).astype(np.int64), max(w - 2, 0))
    fr, fc = r - r0, c - c0
    n = r.size
    r1, c1 = np.minimum(r0 + 1, h - 1), np.minimum(c0 + 1, w - 1)
    J = np.stack([r0 * w + c0, r0 * w + c1, r1 * w + c0, r1 * w + c1], 1).ravel()
    V = np.stack([(1 - fr) * (1 - fc), (1 - fr) * fc, fr * (1 - fc), fr * fc], 1).ravel()
    return sparse.csr_matrix((V, (np.repeat(np.arange(n), 4), J)), shape=(n, h * w))


def _joint(v, rows, cols, shape, g, s, ok, slopes, D, smoothing=JOINT_SMOOTHING, n_solves=JOINT_SOLVES,
           max_side=None, offset_ridge=None, priors=None, ridge0=None, n_irls=0, edge_k=3.0, edge_floor=0.0,
           edge_scale="mad", edge_mode="all", edge_refactor=False):
    """Offsets and slopes as the posterior mean of a Gaussian model, jointly with a thin-plate image.

    ``v = A x + a_g + b_g s + e``: ``x`` with the thin-plate prior ``λ E(x)`` (``λ = smoothing · n / N``,
    the plane-free energy of :func:`afmscan.recon.thin_plate._thin_plate_matrix`), offsets and slopes
    with Gaussian priors whose variances come from the pairwise estimator's median match
    (:func:`_pairwise`: zero for offset-free data, then no correction), and the misfit ``e``'s
    variance ``σ²`` re-estimated from the corrected samples (``σ̂² = (v - Bθ)ᵀ r / n``, ``r`` the
    residual, which for the interpolating limit is the spline energy's estimate of ``σ²``). One
    sparse system in ``(x, θ)``: ``(KᵀK + diag(λT, σ²/σ_a², σ²/σ_b²)) (x, θ) = Kᵀ v``, ``K = [A B]``,
    factorised directly once (SuperLU, nested-dissection order, the θ unknowns last), the later solves
    by conjugate gradients preconditioned by that factor. ``offset_ridge`` given: one solve with that
    ``σ²/σ_a²`` (the gate's refit reuses the full data's, and with ``priors``, a :func:`_pairwise` info dict
    of the full data, its prior variances). ``ridge0``: the first solve's ``σ²/σ_a²`` (default
    :data:`JOINT_RIDGE0`); a guess near the fitted one makes the second solve's conjugate gradients short.

    ``n_irls`` > 0 (research; :data:`JOINT_EDGE` sets it for :func:`correct_path_offsets`, off by default):
    that many reweightings of the thin-plate energy, each term ``D_kᵀ diag(w) D_k`` weighted by Huber's
    ``w = max(edge_floor, min(1, edge_k s / |m|))``, ``s`` the curvatures' robust sd (``edge_scale="mad"``)
    or rms. ``edge_mode="all"``: ``m`` each term's own curvature; ``"along"``: at every pixel the
    largest along-row or mixed curvature in its 3 × 3 neighbourhood (an offset between paths makes
    across-row curvature only, so it is not taken for an edge), applied to all three terms. Each
    reweighted system is solved by conjugate gradients preconditioned by the unweighted factor
    (``edge_floor`` > 0 and not ``edge_refactor``; else factorised anew), warm-started from the previous
    solution."""


    P = ok.size
    if priors is None:
        _, _, pinfo = _pairwise(v, rows, cols, g, s, ok, slopes, D)
    else:
        pinfo = {k: priors[k] for k in ("n_pairs", "n_paired_paths", "offset_prior_sd_m", "slope_prior_sd_m_per_px",
                                        "max_gap_px")}
    sa2 = pinfo["offset_prior_sd_m"] ** 2
    cnt = np.bincount(g, ok[g].astype(float), P)
    Lmed = float(np.median(cnt[ok])) if ok.any() else 1.0
    # slopes: the pairwise fit's prior, at least what makes a slope's end-to-end change as large as an offset
    sb2 = max(pinfo["slope_prior_sd_m_per_px"] ** 2, sa2 / max(Lmed, 1.0) ** 2)
    info = {**pinfo, "joint_smoothing": smoothing, "coarsen": 1, "n_solves": 0, "sigma_m": None,
            "slope_prior_sd_m_per_px": float(np.sqrt(sb2)) if slopes else 0.0,
            "slope_prior_sd_m_per_px_pairs": pinfo["slope_prior_sd_m_per_px"]}
    a, b = np.zeros(P), np.zeros(P)
    if not sa2 > 0 or not ok.any():
        return a, b, info
    f = max(1, int(np.ceil(max(shape) / (JOINT_MAX_SIDE if max_side is None else max_side))))
    h, w = -(-shape[0] // f), -(-shape[1] // f)
    n = v.size
    A = _bilinear_matrix(rows / f, cols / f, h, w)
    sel = ok[g]
    pmap = np.full(P, -1)
    pmap[ok] = np.arange(int(ok.sum()))
    k = int(ok.sum())
    ii = np.flatnonzero(sel)
    colsB = [pmap[g[ii]]] + ([k + pmap[g[ii]]] if slopes else [])
    valsB = [np.ones(ii.size)] + ([s[ii]] if slopes else [])
    nt = k * (2 if slopes else 1)
    Bm = sparse.csr_matrix((np.concatenate(valsB), (np.tile(ii, len(colsB)), np.concatenate(colsB))),
                           shape=(n, nt))
    K = sparse.hstack([A, Bm]).tocsr()
    lam = smoothing * n / (shape[0] * shape[1]) / f ** 2        # the energy on a grid of spacing f
    KtK = (K.T @ K).tocsr()
    perm = np.concatenate([_dissection(h, w), h * w + np.arange(nt)])
    T = sparse.block_diag([lam * _thin_plate_energy(h, w), sparse.csr_matrix((nt, nt))]).tocsr()
    rhs = np.asarray(K.T @ v).reshape(-1)
    th, sig2 = np.zeros(nt), 1.0
    H0 = (KtK + T).tocsr()
    lu = None
    r_a = float(offset_ridge) if offset_ridge is not None else JOINT_RIDGE0 if ridge0 is None else float(ridge0)
    for it in range(1 if offset_ridge is not None else max(1, int(n_solves))):
        if it:
            r_a = sig2 / sa2
        ridge = np.concatenate([np.full(k, r_a)] + ([np.full(k, r_a * sa2 / sb2)] if slopes else []))
        sol, lu, n_cg = _solve_joint(H0, rhs, perm, h * w, ridge, lu)
        res = v - K @ sol
        th = sol[h * w:]
        sig2 = max(float((v - Bm @ th) @ res) / n, 1e-300)
        info["n_solves"] = it + 1
        info["n_cg"] = info.get("n_cg", 0) + n_cg
    if n_irls:
        ops = _curvature_ops(h, w)
        for _ in range(int(n_irls)):
            x = sol[:h * w]
            cur = [D @ x for _, D in ops]
            if edge_mode == "along":
                # the along-row curvature (which a path's offset does not make) at every pixel, then each
                # term's weight at its stencil's centre
                X = x.reshape(h, w)
                m = np.zeros((h, w))
                m[:, 1:-1] = np.abs(X[:, 2:] - 2 * X[:, 1:-1] + X[:, :-2])
                rc = np.abs(X[1:, 1:] - X[1:, :-1] - X[:-1, 1:] + X[:-1, :-1])
                m[:-1, :-1] = np.maximum(m[:-1, :-1], rc)
                m = maximum_filter(m, size=3)
                sc = 1.4826 * float(np.median(m)) if edge_scale == "mad" else float(np.sqrt(np.mean(m ** 2)))
                W = np.maximum(edge_floor, np.minimum(1.0, max(edge_k * sc, 1e-300) / np.maximum(m, 1e-300)))
                wts = [W[1:-1, :].ravel(), np.minimum(np.minimum(W[:-1, :-1], W[1:, 1:]), np.minimum(W[:-1, 1:], W[1:, :-1])).ravel(),
                       W[:, 1:-1].ravel()]
            else:
                mag = np.abs(np.concatenate(cur))
                sc = (1.4826 * float(np.median(mag)) if edge_scale == "mad" else float(np.sqrt(np.mean(mag ** 2))))
                delta = max(edge_k * sc, 1e-300)
                wts = [np.maximum(edge_floor, np.minimum(1.0, delta / np.maximum(np.abs(u), 1e-300))) for u in cur]
            Tw = sum(cw * (D.T @ sparse.diags(wt) @ D) for (cw, D), wt in zip(ops, wts))
            Hw = (KtK + sparse.block_diag([lam * Tw, sparse.csr_matrix((nt, nt))])).tocsr()
            pre = lu if edge_floor > 0 and not edge_refactor else None
            sol, _, n_cg = _solve_joint(Hw, rhs, perm, h * w, ridge, pre, max_iter=JOINT_MAX_CG, x0=sol)
            info["n_irls"] = info.get("n_irls", 0) + 1
            info["n_cg_irls"] = info.get("n_cg_irls", 0) + n_cg
        th = sol[h * w:]
        res = v - K @ sol
        sig2 = max(float((v - Bm @ th) @ res) / n, 1e-300)
    a[ok] = th[:k]
    if slopes:
        b[ok] = th[k:]
    info.update(coarsen=f, sigma_m=float(np.sqrt(sig2)), offset_ridge=float(r_a))
    return a, b, info


_THIN_PLATE = {}


def _thin_plate_energy(h, w):
    """:func:`afmscan.recon.thin_plate._thin_plate_matrix` of the grid, cached (an estimate's selection
    builds it 4-6 times: 0.08 s each at 256²)."""
    if (h, w) not in _THIN_PLATE:
        _THIN_PLATE.clear()
        _THIN_PLATE[(h, w)] = _thin_plate_matrix(h, w)
    return _THIN_PLATE[(h, w)]


def _curvature_ops(h, w):
    """The thin-plate energy's terms ``(weight, D)``: ``T = Σ weight DᵀD`` (:func:`_thin_plate_matrix`)."""
    d1h, d2h = _diff_matrices(h)
    d1w, d2w = _diff_matrices(w)
    return [(1.0, sparse.kron(d2h, sparse.eye(w)).tocsr()), (2.0, sparse.kron(d1h, d1w).tocsr()),
            (1.0, sparse.kron(sparse.eye(h), d2w).tocsr())]


def _solve_joint(H0, rhs, perm, N, ridge, lu=None, tol=None, max_iter=50, x0=None):
    """Solve ``(H0 + diag(0, ridge)) u = rhs`` (``N`` image unknowns, then θ); returns ``(u, lu, n_cg)``.

    Without ``lu``: a sparse LU (SuperLU, diagonal pivots, in the order ``perm``; in
    :data:`JOINT_FACTOR_DTYPE`; ``lu`` is returned as ``(factor, dtype)``), then conjugate gradients preconditioned by it to ``tol`` (in single
    precision the factor's own solve errs by about 1 %, and 2-4 iterations mend it). With the LU of an
    earlier ridge (or weight, or reweighting): conjugate gradients preconditioned by it (the ridges are
    small against the paths' own ``BᵀB``, so a handful of iterations). ``x0``: the conjugate gradients'
    start (default: the factor's solve)."""

    tol = JOINT_CG_TOL if tol is None else tol
    H = (H0 + sparse.diags(np.concatenate([np.zeros(N), ridge]))).tocsr()
    if lu is None:
        dt = np.dtype(JOINT_FACTOR_DTYPE)
        lu = (splu(H[perm][:, perm].tocsc().astype(dt), permc_spec="NATURAL", diag_pivot_thresh=0.0,
                   options={"SymmetricMode": True}), dt)

    def pre(r):
        z = np.empty_like(r)
        z[perm] = lu[0].solve(r[perm].astype(lu[1]))
        return z

    u = pre(rhs)
    r0 = np.sqrt(abs(float(rhs @ u))) or 1.0
    if x0 is not None:                  # a warm start (the tolerance stays relative to the right-hand side)
        u = np.array(x0, np.float64)
    r = rhs - H @ u
    z = pre(r)
    p = z.copy()
    rz = float(r @ z)
    it = 0
    while it < max_iter and np.sqrt(abs(rz)) > tol * r0:
        Hp = H @ p
        al = rz / float(p @ Hp)
        u += al * p
        r -= al * Hp
        z = pre(r)
        rzn = float(r @ z)
        p = z + (rzn / rz) * p
        rz = rzn
        it += 1
    return u, lu, it


def _select_smoothing(red, v, ok, slopes, D, pinfo, seed, method, kw, start=JOINT_SMOOTHING, joint_kw=None):
    """The joint estimator's thin-plate weight chosen by held-out paths (``joint_smoothing="cv"``).

    The gate's hold-out (a quarter of the paths, ``seed``): for each weight the offsets and slopes are
    estimated from the training paths alone (:func:`_joint` with the full data's prior variances
    ``pinfo``, its own misfit variance), the training samples corrected and reconstructed (``method``),
    and the held-out paths' detrended RMS error scored (:func:`_detrended_rms`). The weights walk from
    ``start`` by :data:`JOINT_SMOOTHING_STEP` upwards while the score falls, else downwards, within
    :data:`JOINT_SMOOTHING_BOUNDS` (3-4 weights typically). Returns ``(weight, {weight: score}, score
    without correction, the first ``σ²/σ_a²`` of the chosen weight's solves)``: the full data's estimate then
    starts from the same, so that it is the procedure that was scored (the two solves' result depends on
    the start: on smooth synthetic maps starting from the fitted ratio lost a sixth of the recovery). The gate reuses the scores (the chosen weight's is the minimum over the
    weights tried, so slightly optimistic). ``joint_kw``: more options of :func:`_joint` (the edge-aware
    reweighting, :data:`JOINT_EDGE`)."""
    g, r, c, shape = red.g, red.rows, red.cols, red.shape
    held, _ = holdout_split(r, c, 0.25, seed)
    train = ~held
    P = ok.size
    ok_t = ok & (np.bincount(g, train, P) == np.bincount(g, minlength=P))

    def score(corr):
        img = reconstruct((v - corr)[train], r[train], c[train], shape, method=method, **kw)
        return _detrended_rms(red, v - map_coordinates(img, [r, c], order=1, mode="nearest"), held)

    scores, ridges, starts = {}, {}, {}

    def at(sm):
        if sm not in scores:
            near = min(ridges, key=lambda k: abs(np.log(k / sm)), default=None)
            starts[sm] = None if near is None else ridges[near] * (sm / near) ** JOINT_RIDGE_POWER
            a_t, b_t, inf = _joint(v[train], r[train], c[train], shape, g[train], red.s[train], ok_t, slopes, D,
                                   smoothing=sm, priors=pinfo, ridge0=starts[sm], **(joint_kw or {}))
            ridges[sm] = inf.get("offset_ridge", JOINT_RIDGE0)
            scores[sm] = score(red.B(np.concatenate([a_t, b_t])) * train)
        return scores[sm]

    lo, hi = JOINT_SMOOTHING_BOUNDS
    best = float(start)
    at(best)
    for step in (JOINT_SMOOTHING_STEP, 1.0 / JOINT_SMOOTHING_STEP):
        moved = False
        while True:
            nxt = float(f"{best * step:.12g}")
            if not lo * (1 - 1e-9) <= nxt <= hi * (1 + 1e-9) or not at(nxt) < scores[best]:
                break
            best, moved = nxt, True
        if moved:
            break
    return best, scores, score(np.zeros_like(v)), starts[best]


def _detrended_rms(red, e, held):
    """RMS of ``e`` on the held-out samples after each path's own offset and slope."""
    w = held.astype(np.float64) * red.w
    P = red.P
    cnt = np.bincount(red.g, w, P)
    ss = np.bincount(red.g, w * red.s ** 2, P)
    a = np.bincount(red.g, w * e, P) / np.maximum(cnt, 1)
    b = np.bincount(red.g, w * e * red.s, P) / np.where(ss > 0, ss, 1.0)
    res = (e - a[red.g] - b[red.g] * red.s) * w
    return float(np.sqrt(np.sum(res ** 2) / max(w.sum(), 1.0)))


def _gate(red, values, corr, seed, method, params, refit=None):
    """Held-out paths' detrended RMS predicted from the rest, with and without the correction.

    ``refit(train)``, when given, re-estimates the corrections from the training paths alone (the
    pairwise estimator: cross-fitted, so the held-out paths do not vote for their own correction);
    otherwise the full-data corrections are used (biased towards keeping them)."""
    held, _ = holdout_split(red.rows, red.cols, 0.25, seed)
    if refit is not None:
        corr = refit(~held)
    out = {}
    for name, v in (("without", values), ("with", values - corr)):
        img = reconstruct(v[~held], red.rows[~held], red.cols[~held], red.shape, method=method, **params)
        e = values - map_coordinates(img, [red.rows, red.cols], order=1, mode="nearest")
        out[name] = _detrended_rms(red, e, held)
    out["cross_fitted"] = refit is not None
    return out


def correct_path_offsets(values, rows, cols, shape, *, path_id=None, method="tps", estimator=DEFAULT_ESTIMATOR,
                         slopes=True, n_outer=N_OUTER, max_gap_px=MAX_GAP_PX, tol=1e-4, smoothing=SMOOTHING, offset_sd_m=None, gate=True, seed=0,
                         min_path_samples=MIN_PATH_SAMPLES, operator="bilinear", joint_smoothing="cv", **params):
    """Estimate each path's height offset and slope jointly with the image, and reconstruct.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights, metres.
    rows, cols : array_like, shape (n,)
        Positions, pixels, in acquisition order.
    shape : tuple of int
        ``(rows, cols)`` of the image.
    path_id : array_like of int, shape (n,), optional
        The path of each sample. Default: the runs of consecutive samples along a row
        (:func:`afmscan.recon.auto.sample_groups`); runs shorter than ``min_path_samples``
        are then left uncorrected (they still constrain the surface).
    method : str
        The final reconstruction's method (:data:`afmscan.recon.api.METHODS`; default ``"tps"``).
    estimator : {"joint", "pairs", "spline"}
        ``"joint"`` (default): jointly with a thin-plate image as one Gaussian posterior mean, the
        priors' variances from the pairwise differences (module docstring). ``"pairs"``: from the
        differences of paths that pass within ``max_gap_px`` rows,
        weighted by the surface's own variability and with a fitted prior (paths along rows only;
        others are left uncorrected). ``"spline"``: jointly with a thin-plate image (any paths).
    slopes : bool
        Also fit a slope per path (default True); False fits offsets only.
    n_outer : int
        ``"spline"``: conjugate-gradient iterations at most, one thin-plate fit each (:data:`N_OUTER`).
    max_gap_px : int
        ``"pairs"`` (and the priors of ``"joint"``): the largest row gap compared (:data:`MAX_GAP_PX`).
    tol : float
        Stop when the preconditioned residual of the reduced system falls below ``tol`` of
        its start.
    smoothing : float
        ``"spline"``: the estimator's thin-plate smoothing (:data:`SMOOTHING`).
    joint_smoothing : "cv" or float
        ``"joint"``: the image prior's thin-plate weight. ``"cv"`` (default): chosen by the held-out
        paths (:func:`_select_smoothing`, from :data:`JOINT_SMOOTHING` by factors of
        :data:`JOINT_SMOOTHING_STEP`: three to four more estimates and reconstructions); a number: that
        weight (:data:`JOINT_SMOOTHING` is the earlier fixed default). Images wider than
        :data:`JOINT_MAX_SIDE` (the joint solve on a coarsened grid) keep :data:`JOINT_SMOOTHING`: there the
        hold-out ranked the weights unlike the offsets' errors (PTO at 512²: it chose 10, 53 % recovered
        against 60 % at 0.1; gold: 100, 71 % against 65 %; PTO at 256² coarsened by 2: 10, -10 points).
    offset_sd_m : float, optional
        ``"spline"``: prior rms of the offsets (Gaussian; the slopes' prior rms is this over 20 px). Its
        weight against the surface's uses the surface roughness fitted to the samples
        (``vᵀ M v / n``). Default: none (early stopping regularises).
    gate : bool
        Keep the correction only if it improves the prediction of held-out paths (default True;
        module docstring; :data:`GATE_RATIO`): two reconstructions more, and for ``"pairs"`` one
        more (cheap) estimate from the training paths alone.
    seed : int
        Seed of the gate's hold-out (and of ``auto``'s, for ``method="auto"``).
    min_path_samples : int
        Fewest samples per path (:data:`MIN_PATH_SAMPLES`).
    operator : {"bilinear", "nearest"}
    **params
        Passed to the final reconstruction (e.g. ``seed`` of ``auto``).

    Returns
    -------
    PathOffsetResult

    Raises
    ------
    InputError
        For a ``path_id`` of the wrong length or with a path of fewer than
        ``min_path_samples`` samples, fewer than 2 paths, or bad options.

    Examples
    --------
    >>> yy, xx = np.mgrid[0:32, 0:32]
    >>> z = 1e-9 * np.sin(xx / 6.0) * np.cos(yy / 7.0)
    >>> rows = np.repeat(np.arange(0, 32, 2), 16)
    >>> cols = np.tile(np.arange(8, 24), 16)
    >>> off = np.repeat(np.tile([1e-9, -1e-9], 8), 16)
    >>> res = correct_path_offsets(z[rows, cols] + off, rows, cols, (32, 32), slopes=False)
    >>> bool(np.sqrt(np.mean((res.offsets_m - np.tile([1e-9, -1e-9], 8)) ** 2)) < 0.3e-9)
    True
    """
    t0, c0 = time.perf_counter(), time.process_time()
    v = np.asarray(values, np.float64).reshape(-1)
    r = np.asarray(rows, np.float64).reshape(-1)
    c = np.asarray(cols, np.float64).reshape(-1)
    if not (r.size == c.size == v.size):
        raise InputError(f"values, rows and cols must have the same length, got {v.size}, {r.size}, {c.size}")
    if isinstance(n_outer, bool) or int(n_outer) != n_outer or n_outer < 1:
        raise InputError(f"n_outer must be a positive integer, got {n_outer!r}")
    if isinstance(min_path_samples, bool) or int(min_path_samples) != min_path_samples or min_path_samples < 2:
        raise InputError(f"min_path_samples must be an integer >= 2, got {min_path_samples!r}")
    if estimator not in ESTIMATORS:
        raise InputError(f"estimator must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
    if isinstance(max_gap_px, bool) or int(max_gap_px) != max_gap_px or max_gap_px < 1:
        raise InputError(f"max_gap_px must be a positive integer, got {max_gap_px!r}")
    if offset_sd_m is not None and not (offset_sd_m > 0):
        raise InputError(f"offset_sd_m must be positive, got {offset_sd_m!r}")
    if not (isinstance(joint_smoothing, str) and joint_smoothing == "cv") and not (
            isinstance(joint_smoothing, (int, float)) and not isinstance(joint_smoothing, bool)
            and np.isfinite(joint_smoothing) and joint_smoothing > 0):
        raise InputError(f"joint_smoothing must be 'cv' or a positive number, got {joint_smoothing!r}")
    kw = dict(params)
    if method not in ("biharmonic", "linear"):
        kw.setdefault("operator", operator)
    if method == "auto":
        kw.setdefault("seed", seed)           # auto's hold-out seed: the same as the gate's
    g, ok = _labels(path_id, r, c, int(min_path_samples))
    red = _Reduced(v, r, c, tuple(shape), g, ok, float(smoothing), operator)
    P = red.P
    ridge = np.zeros(2 * P)
    active = np.concatenate([ok, ok & bool(slopes)])
    if offset_sd_m is not None and estimator == "spline":
        mu = float(v @ red.M(v)) / max(v.size - 3, 1)
        ridge[:P] += mu / offset_sd_m ** 2
        ridge[P:] += mu / (offset_sd_m / 20.0) ** 2
    pinfo_pairs = sel = ridge_sel = None
    sm = JOINT_SMOOTHING if isinstance(joint_smoothing, str) else float(joint_smoothing)
    if estimator == "pairs":
        a, b, pinfo = _pairwise(v, r, c, g, red.s, ok, bool(slopes), int(max_gap_px))
        th, it, rel = np.concatenate([a, b]), 0, None
    elif estimator == "joint":
        _, _, pinfo_pairs = _pairwise(v, r, c, g, red.s, ok, bool(slopes), int(max_gap_px))
        coarse = max(shape) > JOINT_MAX_SIDE          # the joint solve runs on a coarsened grid
        joint_kw = dict(JOINT_EDGE)
        if isinstance(joint_smoothing, str) and pinfo_pairs["offset_prior_sd_m"] > 0 and ok.any() and not coarse:
            sm, sel_scores, sel_without, ridge_sel = _select_smoothing(red, v, ok, bool(slopes), int(max_gap_px), pinfo_pairs,
                                                            seed, method, kw, joint_kw=joint_kw)
            sel = {"with": sel_scores[sm], "without": sel_without, "cross_fitted": True,
                   "smoothing_scores": {f"{k:g}": float(x) for k, x in sorted(sel_scores.items())}}
        a, b, pinfo = _joint(v, r, c, tuple(shape), g, red.s, ok, bool(slopes), int(max_gap_px), smoothing=sm,
                             priors=pinfo_pairs, ridge0=ridge_sel, **joint_kw)
        pinfo["joint_smoothing_selected"] = sel is not None
        pinfo["joint_smoothing_coarse"] = bool(coarse)
        th, it, rel = np.concatenate([a, b]), pinfo["n_solves"], None
    else:
        th, it, rel = _pcg(red, v, int(n_outer), float(tol), ridge, active)
        pinfo = {}
    th = red.gauge(th)
    if not slopes:                   # the gauge's col-plane part is an offset-only fit there
        th[P:] = 0.0
    corr = red.B(th)
    diag = {"n_paths": int(P), "n_corrected": int(ok.sum()), "n_iter": int(it), "n_fits": red.n_fits,
            "rel_residual": rel, "slopes": bool(slopes), "offset_sd_m": offset_sd_m,
            "offset_rms_m": float(np.sqrt(np.mean(th[:P][ok] ** 2))),
            "slope_rms_m_per_px": float(np.sqrt(np.mean(th[P:][ok] ** 2))),
            "applied": True, "gate": None, "method": method, "estimator": estimator, **pinfo}
    if gate:
        def refit(train):
            ok_t = ok & (np.bincount(g, train, P) == np.bincount(g, minlength=P))
            if estimator == "joint":           # the held-out samples left out of the surface too
                a_t, b_t, _ = _joint(v[train], r[train], c[train], tuple(shape), g[train], red.s[train],
                                     ok_t, bool(slopes), int(max_gap_px), smoothing=sm,
                                     offset_ridge=pinfo.get("offset_ridge"), priors=pinfo_pairs, **joint_kw)
            else:
                a_t, b_t, _ = _pairwise(v, r, c, g, red.s, ok_t, bool(slopes), int(max_gap_px))
            return red.B(np.concatenate([a_t, b_t])) * train
        sc = sel if sel is not None else _gate(red, v, corr, seed, method, kw,
                                               refit if estimator in ("pairs", "joint") else None)
        diag["gate"] = {**sc, "ratio": sc["with"] / sc["without"] if sc["without"] > 0 else 1.0,
                        "threshold": GATE_RATIO}
        if not diag["gate"]["ratio"] < GATE_RATIO:
            diag["applied"] = False
            th = np.zeros_like(th)
            corr = np.zeros_like(v)
    vc = v - corr
    res = reconstruct(vc, r, c, tuple(shape), method=method, return_info=True, **kw)
    diag["time_s"] = time.perf_counter() - t0
    diag["cpu_s"] = time.process_time() - c0
    return PathOffsetResult(vc, res.image, th[:P], th[P:], g, res, diag)
