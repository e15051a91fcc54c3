"""JSON for results that hold numpy scalars and arrays."""

from __future__ import annotations

import numpy as np

__all__ = ["json_default"]


def json_default(o):
    """``json.dumps(..., default=json_default)``: numpy scalars and arrays as Python values."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
