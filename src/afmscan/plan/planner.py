"""The sub-sampling planner: pattern, target list, visit order and stage setpoints."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field

import numpy as np

from .grid import GridGeometry
from .._shared.errors import InputError
from .._shared.fileio import atomic_open
from .ordering import ORDERINGS, order_targets, travel_m
from .._shared.validate import check_fraction, check_int, check_shape
from .paths import CONTINUOUS_PATTERNS, DEFAULT_TS_S, plan_path
from .patterns import mupaths, random_pixels

__all__ = ["DEFAULT_SHAPE", "MUPATH_LENGTH_OF_WIDTH", "PATTERNS", "TARGET_PATTERNS", "CONTINUOUS_PATTERNS", "ScanPlan", "plan_scan", "plan_pattern",
           "is_continuous", "save_plan_csv"]

#: Patterns made of targets, visited by the scan state machine (move, engage, scan, tip up);
#: ``adaptive`` chooses its μ-paths round by round from the data (:mod:`afmscan.plan.adaptive`).
TARGET_PATTERNS = ("random", "mupath", "lines", "raster", "adaptive")
#: Every pattern: the target patterns, then the continuous paths of :mod:`afmscan.plan.paths`.
PATTERNS = TARGET_PATTERNS + CONTINUOUS_PATTERNS


def is_continuous(pattern):
    """True for a continuous path (tip engaged throughout), False for a target pattern."""
    if pattern in CONTINUOUS_PATTERNS:
        return True
    if pattern in TARGET_PATTERNS:
        return False
    raise InputError(f"unknown pattern {pattern!r}; use one of {', '.join(PATTERNS)}")


@dataclass(frozen=True)
class ScanPlan(GridGeometry):
    """An ordered list of scan targets over an image grid.

    Each target is a segment ``(row, col_start, length_px)`` scanned left to right along
    its row; a point target has length 1. Stage coordinates: ``x = col * dx``,
    ``y = row * dy`` metres from pixel (0, 0), row 0 at the top of the image.

    Attributes
    ----------
    shape : (int, int)
        ``(rows, cols)``.
    size_m : (float, float)
        Physical ``(width, height)`` of the image, metres.
    pattern : str
    fraction_target : float
    segments : ndarray of int (n, 3)
        In visit order.
    mask : ndarray of bool
        Pixels the plan measures.
    ordering : str
    travel_m : float
        Straight-line travel between targets in this order.
    travel_by_ordering_m : dict
        The same for every ordering tried, for comparison.
    seed : int
    rounds : dict or None
        An adaptive plan's rounds (:func:`afmscan.plan.adaptive.plan_adaptive`): the round of
        each target in visit order (``round_of_target``), the count per round, the options.
    """

    shape: tuple
    size_m: tuple
    pattern: str
    fraction_target: float
    segments: np.ndarray = field(repr=False)
    mask: np.ndarray = field(repr=False)
    ordering: str
    travel_m: float
    travel_by_ordering_m: dict
    seed: int
    rounds: dict = field(default=None, repr=False)

    @property
    def n_targets(self):
        return len(self.segments)

    @property
    def fraction(self):
        """Fraction of the grid's pixels the plan measures."""
        return float(self.mask.mean())

    @property
    def starts_m(self):
        dy, dx = self.pixel_size_m
        s = self.segments
        return np.column_stack([s[:, 1] * dx, s[:, 0] * dy]).astype(float)

    @property
    def ends_m(self):
        dy, dx = self.pixel_size_m
        s = self.segments
        return np.column_stack([(s[:, 1] + s[:, 2] - 1) * dx, s[:, 0] * dy]).astype(float)

    def summary(self):
        """JSON-ready facts of the plan."""
        lengths = self.segments[:, 2] if self.n_targets else np.zeros(1)
        return {
            "pattern": self.pattern, "shape": list(self.shape), "size_m": list(self.size_m),
            "pixel_size_m": list(self.pixel_size_m), "fraction_target": self.fraction_target,
            "fraction": self.fraction, "n_targets": self.n_targets,
            "n_pixels": int(self.mask.sum()), "segment_length_px": int(np.max(lengths)),
            "ordering": self.ordering, "travel_m": self.travel_m,
            "travel_by_ordering_m": self.travel_by_ordering_m, "seed": self.seed,
            **({} if self.rounds is None else {"rounds": {
                "counts": list(self.rounds["counts"]), "known_rounds": self.rounds.get("known_rounds"),
                "config": self.rounds.get("config")}}),
        }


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
    else:
        raise InputError(f"unknown pattern {pattern!r}; use one of {', '.join(PATTERNS)}")
    return np.asarray(segs, np.int64).reshape(-1, 3), mask


#: Smallest pixel accepted (1 pm): below that a size was surely given in the wrong unit.
MIN_PIXEL_M = 1e-12

#: The image grid when none is given (rows, cols): the paper's 512 x 512.
DEFAULT_SHAPE = (512, 512)

#: The μ-path length when none is given, as a share of the image width: the paper's 500 nm on
#: its 5 µm scans, so that a 0.3 µm and a 50 µm scan both plan with the defaults.
MUPATH_LENGTH_OF_WIDTH = 0.1


def check_plan_geometry(shape, size_m, pattern="mupath", mupath_length_m=None):
    """Check a plan's grid, physical size and μ-path length.

    Returns
    -------
    shape : (int, int)
    size_m : (float, float)
        ``(width, height)``; a single width is square pixels.
    mupath_px : int
        The μ-path length in pixels (1 for patterns without μ-paths).
    """
    h, w = check_shape(shape)
    if np.isscalar(size_m):
        size_m = (float(size_m), float(size_m) * h / w)
    size_m = tuple(float(s) for s in size_m)
    if len(size_m) != 2 or not all(np.isfinite(s) and s > 0 for s in size_m):
        raise InputError(f"the image size must be positive lengths, got {size_m!r}")
    dx = size_m[0] / w
    dy0 = size_m[1] / h
    if min(dx, dy0) < MIN_PIXEL_M:
        raise InputError(f"--size {size_m[0]:g} x {size_m[1]:g} m over {w} x {h} px gives pixels of "
                         f"{dx:.3g} x {dy0:.3g} m, below {MIN_PIXEL_M:g} m: give the image width with its unit, "
                         f"e.g. --size 5um")
    with_paths = pattern in ("mupath", "adaptive")
    if mupath_length_m is None:
        mupath_length_m = MUPATH_LENGTH_OF_WIDTH * size_m[0]
    if with_paths and not (np.isfinite(mupath_length_m) and mupath_length_m > 0):
        raise InputError(f"--mupath-length must be a positive length, got {mupath_length_m!r} m")
    mupath_px = max(1, int(round(mupath_length_m / dx))) if with_paths else 1
    if mupath_px > w:
        raise InputError(f"--mupath-length {mupath_length_m:g} m is {mupath_px} pixels of {dx:.3g} m (--size "
                         f"{size_m[0]:g} m over {w} px); a μ-path fits in one row: at most {w * dx:.3g} m")
    return (h, w), size_m, mupath_px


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
        from .adaptive import plan_adaptive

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
