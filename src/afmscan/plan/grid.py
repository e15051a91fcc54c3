"""The geometry every plan shares: its pixel grid over a physical field."""

from __future__ import annotations

import numpy as np

__all__ = ["GridGeometry"]


class GridGeometry:
    """Pixel size and centre of a plan with ``shape`` ``(rows, cols)`` over ``size_m``
    ``(width, height)`` in metres (mixed into :class:`~afmscan.plan.planner.ScanPlan` and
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
