"""Writing matplotlib figures whole or not at all (through the one atomic writer)."""

from __future__ import annotations

import os

from .._shared.fileio import atomic_open
from ._lazy import pyplot

__all__ = ["save_figure"]


def save_figure(fig, path, dpi=120, overwrite=False):
    """Save ``fig`` to ``path`` atomically, close it, and return the path.

    The format follows the extension (PNG when there is none); ``overwrite=False`` refuses
    an existing file.
    """
    plt = pyplot()
    path = os.fspath(path)
    fmt = os.path.splitext(path)[1].lstrip(".").lower() or "png"
    try:
        with atomic_open(path, "wb", overwrite=overwrite) as fh:
            fig.savefig(fh, dpi=dpi, format=fmt)
    finally:
        plt.close(fig)
    return path
