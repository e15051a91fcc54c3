"""The sub-sampling planner: pattern, target list, visit order and stage setpoints."""

from __future__ import annotations

import csv

import numpy as np

from .adaptive import adaptive_budget, plan_adaptive
from .grid import DEFAULT_SHAPE, MUPATH_LENGTH_OF_WIDTH, ScanPlan, check_plan_geometry
from .._shared.errors import InputError
from .._shared.fileio import atomic_open
from .ordering import ORDERINGS, order_targets, travel_m
from .._shared.validate import check_choice, check_fraction, check_int, check_shape
from .paths import CONTINUOUS_PATTERNS, DEFAULT_TS_S, plan_path
from .patterns import mupaths, random_pixels

__all__ = ["DEFAULT_SHAPE", "MUPATH_LENGTH_OF_WIDTH", "PATTERNS", "TARGET_PATTERNS", "CONTINUOUS_PATTERNS", "ScanPlan", "plan_scan", "plan_pattern",
           "target_lengths_px", "is_continuous", "save_plan_csv", "check_plan_geometry"]

#: Patterns made of targets, visited by the scan state machine (move, engage, scan, tip up);
#: ``adaptive`` chooses its μ-paths round by round from the data (:mod:`afmscan.plan.adaptive`).
TARGET_PATTERNS = ("random", "mupath", "lines", "raster", "adaptive")
#: Every pattern: the target patterns, then the continuous paths of :mod:`afmscan.plan.paths`.
PATTERNS = TARGET_PATTERNS + CONTINUOUS_PATTERNS


def is_continuous(pattern):
    """True for a continuous path (tip engaged throughout), False for a target pattern."""
    return check_choice("pattern", pattern, PATTERNS) in CONTINUOUS_PATTERNS


def _segments_from_pattern(shape, pattern, fraction, seed, mupath_px):
    h, w = shape
    rng = np.random.default_rng(seed)
    if pattern == "random":
        mask = random_pixels(shape, fraction, rng)
        r, c = np.nonzero(mask)
        segs = np.column_stack([r, c, np.ones_like(r)])
    elif pattern == "mupath":
        mask, segs = mupaths(shape, fraction, mupath_px, rng)
    elif pattern in ("lines", "raster"):
        n = h if pattern == "raster" else max(1, int(round(fraction * h)))
        rows = np.arange(h) if pattern == "raster" else np.sort(rng.choice(h, size=n, replace=False))
        segs = np.column_stack([rows, np.zeros(n, int), np.full(n, w)])
        mask = np.zeros(shape, bool)
        mask[rows] = True
    elif pattern in CONTINUOUS_PATTERNS:
        raise InputError(f"pattern {pattern!r} is a continuous path, not a set of targets: plan it with "
                         f"plan_pattern or afmscan.plan.paths.plan_path")
    else:                                               # adaptive or unknown: not planned here
        raise InputError(f"pattern {pattern!r} is not a target pattern planned here; use one of "
                         f"random, mupath, lines, raster (or plan_pattern for the others)")
    return np.asarray(segs, np.int64).reshape(-1, 3), mask


def target_lengths_px(shape, size_m, pattern="mupath", fraction=0.1, seed=0, mupath_length_m=None):
    """The lengths in pixels of a target plan's targets, known before they are ordered.

    The same targets as :func:`plan_scan` (same seed), without its ordering, the costly part:
    what a scan of them will cost can be checked before anything is planned. ``adaptive``:
    its μ-paths' budget (:func:`afmscan.plan.adaptive.adaptive_budget`).

    Returns
    -------
    ndarray of int

    Examples
    --------
    >>> L = target_lengths_px((64, 64), 5e-6, "mupath", 0.1)   # 500 nm of 5 um: 6 px μ-paths
    >>> len(L), set(L.tolist())
    (68, {6})
    """
    (h, w), size_m, mupath_px = check_plan_geometry(shape, size_m, pattern, mupath_length_m)
    if pattern == "adaptive":
        return np.full(adaptive_budget((h, w), fraction, mupath_px), mupath_px, np.int64)
    if pattern != "raster":
        fraction = check_fraction(fraction)
    segs, _ = _segments_from_pattern((h, w), pattern, fraction, check_int(seed, "seed", minimum=0), mupath_px)
    return segs[:, 2].copy()


def plan_scan(shape, size_m, pattern="mupath", fraction=0.1, seed=0, mupath_length_m=None,
              ordering="best", compare_orderings=True):
    """Plan a sub-sampled scan.

    Parameters
    ----------
    shape : (int, int)
        Pixel grid ``(rows, cols)``.
    size_m : float or (float, float)
        Physical width (and height) of the image in metres; a single value is square.
    pattern : {"random", "mupath", "lines", "raster", "adaptive"}
        A target pattern (continuous paths: :func:`plan_pattern`). Random pixels; μ-paths (Maxwell & Andersson 2014) of ``mupath_length_m``; a random
        subset of whole scan lines; the full raster (``fraction`` ignored); or adaptive
        μ-paths (:func:`afmscan.plan.adaptive.plan_adaptive`: the plan known before the scan,
        every round chosen on a flat estimate; a scan chooses its later rounds from its data).
    fraction : float
        Target sampled fraction in (0, 1].
    seed : int
    mupath_length_m : float, optional
        μ-path length, metres (default :data:`MUPATH_LENGTH_OF_WIDTH` of the image width: 500 nm,
        i.e. 51 px, on a 512 px, 5 um image).
    ordering : {"best", "serpentine", "greedy", "greedy+2opt"}
        Visit order (see :func:`~afmscan.plan.ordering.order_targets`); ``best`` tries
        them all and keeps the shortest travel. The raster and line patterns are always
        scanned top to bottom.
    compare_orderings : bool
        Also compute the travel of every other ordering (for the report).

    Returns
    -------
    ScanPlan
    """
    if pattern == "adaptive":
        return plan_adaptive(shape, size_m, fraction, seed, mupath_length_m, ordering=ordering)
    check_shape(shape)
    seed = check_int(seed, "seed", minimum=0)
    if pattern != "raster":
        fraction = check_fraction(fraction)
    if ordering not in ORDERINGS + ("best",):
        raise InputError(f"unknown ordering {ordering!r}; use best or one of {', '.join(ORDERINGS)}")
    (h, w), size_m, mupath_px = check_plan_geometry(shape, size_m, pattern, mupath_length_m)
    dx = size_m[0] / w
    segs, mask = _segments_from_pattern((h, w), pattern, fraction, seed, mupath_px)
    dy = size_m[1] / h
    starts = np.column_stack([segs[:, 1] * dx, segs[:, 0] * dy]).astype(float)
    ends = np.column_stack([(segs[:, 1] + segs[:, 2] - 1) * dx, segs[:, 0] * dy]).astype(float)
    centre = ((w - 1) * dx / 2.0, (h - 1) * dy / 2.0)       # the stage starts at the centre
    if pattern in ("lines", "raster"):
        order = np.argsort(segs[:, 0], kind="stable")
        used = "top-to-bottom"
        travels = {used: travel_m(starts, ends, order, centre)}
    else:
        tried = ORDERINGS if (ordering == "best" or compare_orderings) else (ordering,)
        orders = {name: order_targets(starts, ends, name, origin_m=centre) for name in tried}
        travels = {name: travel_m(starts, ends, o, centre) for name, o in orders.items()}
        used = min(travels, key=travels.get) if ordering == "best" else ordering
        order = orders[used]
    return ScanPlan((h, w), size_m, pattern, float(fraction), segs[order], mask, used,
                    travels[used], travels, int(seed))


def plan_pattern(shape, size_m, pattern="mupath", fraction=0.1, seed=0, *, speed_m_per_s=None, frame_time_s=None,
                 Ts_s=DEFAULT_TS_S, mupath_length_m=None, ordering="best", compare_orderings=True, **path_params):
    """Plan any pattern: targets (:func:`plan_scan`) or a continuous path (:func:`plan_path`).

    ``speed_m_per_s`` or ``frame_time_s`` sets a continuous path's speed (ignored, and
    refused for ``frame_time_s``, by target patterns, whose scan speed comes from the line
    rate of :class:`afmscan.sim.scan.ScanTiming`); ``Ts_s`` is the sample period of the
    path's reference; ``path_params`` go to :func:`plan_path`.

    Returns
    -------
    ScanPlan or PathPlan
    """
    if is_continuous(pattern):
        return plan_path(shape, size_m, pattern, fraction, speed_m_per_s=speed_m_per_s, frame_time_s=frame_time_s,
                         Ts_s=Ts_s, seed=seed, **path_params)
    if frame_time_s is not None and pattern != "raster":
        raise InputError(f"--frame-time applies to continuous paths and the raster, not to {pattern!r} "
                         f"(its time follows from its targets)")
    if path_params:
        raise InputError(f"pattern {pattern!r} takes no path parameters ({', '.join(path_params)})")
    return plan_scan(shape, size_m, pattern, fraction, seed, mupath_length_m, ordering, compare_orderings)


def save_plan_csv(plan: ScanPlan, path, force=False):
    """Write the ordered targets as CSV (atomically): index, row, col_start, length_px,
    x_start_m, y_start_m, x_end_m, y_end_m; a continuous path: index, t_s, x_m, y_m at every
    sample of its reference."""
    if getattr(plan, "continuous", False):
        with atomic_open(path, "w", overwrite=force, newline="") as fh:
            wtr = csv.writer(fh)
            wtr.writerow(["index", "t_s", "x_m", "y_m"])
            t = np.arange(plan.n_samples) * plan.Ts_s
            for i, (ti, (x, y)) in enumerate(zip(t, plan.positions_m)):
                wtr.writerow([i, repr(float(ti)), repr(float(x)), repr(float(y))])
        return
    with atomic_open(path, "w", overwrite=force, newline="") as fh:
        wtr = csv.writer(fh)
        wtr.writerow(["index", "row", "col_start", "length_px", "x_start_m", "y_start_m", "x_end_m", "y_end_m"])
        for i, (seg, s, e) in enumerate(zip(plan.segments, plan.starts_m, plan.ends_m)):
            wtr.writerow([i, *map(int, seg), *(repr(float(v)) for v in (*s, *e))])
