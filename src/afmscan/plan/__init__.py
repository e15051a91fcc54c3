"""Sub-sampling patterns: which pixels an AFM scan measures, and in which order.

Target patterns (random pixels, μ-paths, lines, raster: :mod:`.patterns`, :mod:`.planner`)
are visited one target at a time; continuous paths (spiral, square spiral, Lissajous,
rosette, cycloid, zigzag, rotated lines: :mod:`.paths`) are one time-parametrised
reference traced with the tip engaged. :func:`.planner.plan_pattern` plans either.
"""

from .grid import GridGeometry, ScanPlan
from .paths import CONTINUOUS_PATTERNS, PathPlan, plan_path
from .patterns import mask_to_indices, mupaths, random_pixels
from .planner import PATTERNS, is_continuous, plan_pattern

__all__ = ["plan_pattern", "PATTERNS", "is_continuous", "ScanPlan", "GridGeometry", "random_pixels", "mupaths",
           "mask_to_indices", "plan_path", "PathPlan", "CONTINUOUS_PATTERNS"]
