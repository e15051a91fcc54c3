"""The geometry every plan shares: its pixel grid over a physical field, and the target plan.

Below :mod:`.planner` and :mod:`.adaptive` (both build a :class:`ScanPlan` and check their
geometry with :func:`check_plan_geometry`), so neither imports the other to get them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._shared.errors import InputError
from .._shared.validate import check_shape

__all__ = ["GridGeometry", "ScanPlan", "check_plan_geometry", "MIN_PIXEL_M", "DEFAULT_SHAPE",
           "MUPATH_LENGTH_OF_WIDTH"]


class GridGeometry:
    """Pixel size and centre of a plan with ``shape`` ``(rows, cols)`` over ``size_m``
    ``(width, height)`` in metres (mixed into :class:`ScanPlan` and
    :class:`~afmscan.plan.paths.PathPlan`)."""

    __slots__ = ()

    @property
    def pixel_size_m(self):
        """``(dy, dx)``: metres per pixel down the rows and along the columns."""
        return (self.size_m[1] / self.shape[0], self.size_m[0] / self.shape[1])

    @property
    def centre_m(self):
        """``(x, y)`` of the image centre: where the stage rests before and after the scan."""
        dy, dx = self.pixel_size_m
        return np.array([(self.shape[1] - 1) * dx / 2.0, (self.shape[0] - 1) * dy / 2.0])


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

    Examples
    --------
    >>> check_plan_geometry((512, 512), 5e-6)                  # 500 nm μ-paths: 51 px
    ((512, 512), (5e-06, 5e-06), 51)
    >>> check_plan_geometry((256, 512), 5e-6, "random")[1:]
    ((5e-06, 2.5e-06), 1)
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
