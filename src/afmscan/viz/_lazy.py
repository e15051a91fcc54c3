"""The heavy imports of the figures and the Rerun recording, each made on first use.

matplotlib costs about 0.5 s to import and rerun-sdk about as much; only the commands that draw
a figure or write a recording need them, so no module of ``viz`` imports them at its top (the CLI
loads these modules with its commands, and ``afmscan image --no-rrd`` or ``compare`` never log to
Rerun). Every figure module gets ``pyplot`` here, so the Agg backend is chosen in one place.
"""

from __future__ import annotations

__all__ = ["pyplot", "rerun", "rerun_blueprint", "anchored_size_bar"]


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (files only, no display).

    Examples
    --------
    >>> plt = pyplot()
    >>> plt.get_backend().lower()
    'agg'
    """
    import matplotlib  # heavy (~0.5 s): only the figure commands need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # heavy, as above

    return plt


def anchored_size_bar():
    """matplotlib's ``AnchoredSizeBar`` (a scale bar; mpl_toolkits is not loaded by pyplot)."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar  # heavy (matplotlib's toolkit)

    return AnchoredSizeBar


def rerun():
    """The ``rerun`` SDK module."""
    import rerun as rr  # heavy (~0.5 s): only writing a recording needs it

    return rr


def rerun_blueprint():
    """The ``rerun.blueprint`` module (the viewer's layout)."""
    import rerun.blueprint as rrb  # heavy (~0.5 s), as rerun

    return rrb
