"""The layout of an imaging run's Rerun recording: what is drawn where, in which units.

Everything a reader needs is in the panel titles (quantity and unit) and the legends, so
the recording reads without knowing its entity paths:

* left, a grid of equal squares on one colour scale (viridis over the specimen's height
  range): the **scan replay** (tip with a short trail, the measured pixels appearing as
  they are measured, the planned path dimmed underneath), the **specimen**, the
  **reconstruction**, beside it its **posterior std σ** when it has one (``gmrf``; its own
  scale, inferno from 0), the **equal-time raster**, **|reconstruction - specimen|**, and the
  report;
* an adaptive run adds the **estimate** that chose the current round (it changes on
  ``sim_time`` as the rounds go), its planned μ-paths coloured by round, and a second lane
  under the scan state with the **round**;
* right, the **scan state** (move / engage / prescan / scan / tip-up) and per axis
  position with setpoint (µm), tracking error (nm; the disturbance estimate in a tab),
  control u (V) and slew Δu with its bound ±Δu_max (V), all over the same moving window of
  ``sim_time`` that ends at the time cursor, so a replay scrolls them.

The entity paths (``ENTITY``) are the recording's contract with this layout.
"""

from __future__ import annotations

__all__ = ["ENTITY", "STATE_COLOURS", "ROUND_COLOURS", "run_blueprint"]

#: entity path of each logged quantity (``{a}`` is the axis, ``x`` or ``y``)
ENTITY = {
    "state": "/scan/state",
    "round": "/scan/round",
    "plan": "/scan/plan",
    "tip": "/scan/tip",
    "trail": "/scan/trail",
    "samples": "/scan/samples",
    "specimen": "/images/specimen",
    "reconstruction": "/images/reconstruction",
    "uncertainty": "/images/uncertainty",
    "raster": "/images/raster",
    "error": "/images/error",
    "estimate": "/images/estimate",
    "report": "/report",
    "position": "/stage/{a}/position/position",
    "setpoint": "/stage/{a}/position/setpoint",
    "error_nm": "/stage/{a}/error/error",
    "disturbance": "/stage/{a}/disturbance/estimate",
    "u": "/stage/{a}/u/u",
    "du": "/stage/{a}/du/du",
    "du_max": "/stage/{a}/du/du_max",
    "-du_max": "/stage/{a}/du/-du_max",
}

#: colour of adaptive round k (cycled): matplotlib's tab10
ROUND_COLOURS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
                 (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))

#: colour of each scan state on the state timeline and the tip
STATE_COLOURS = {
    "move": (255, 140, 0),
    "engage": (170, 110, 255),
    "prescan": (240, 210, 60),
    "scan": (60, 200, 90),
    "tipup": (90, 170, 255),
}


def _window(seconds):
    """The last ``seconds`` of ``sim_time`` up to the time cursor."""
    import rerun.blueprint as rrb

    return rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.cursor_relative(seconds=-seconds),
                                end=rrb.TimeRangeBoundary.cursor_relative())


def _up_to_cursor():
    import rerun.blueprint as rrb

    return rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.infinite(),
                                end=rrb.TimeRangeBoundary.cursor_relative())


def _image_view(key, title):
    import rerun.blueprint as rrb

    return rrb.Spatial2DView(origin=ENTITY[key], name=title, background=(0, 0, 0))


def run_blueprint(titles, shape, has_raster=True, has_samples=True, window_s=0.15, trail_s=0.03, has_rounds=False,
                  has_uncertainty=False):
    """The default blueprint of an imaging run's recording.

    Parameters
    ----------
    titles : dict
        Panel titles by key: ``replay``, ``specimen``, ``reconstruction``, ``raster``,
        ``error`` (the caller puts the colour scale and the image quality in them).
    shape : (int, int)
        The image's (rows, cols): the replay shows exactly that field.
    has_raster : bool
        Show the equal-time raster.
    has_samples : bool
        The replay has measured pixels (a raster run has none).
    window_s : float
        Width of the moving ``sim_time`` window of the time series, seconds.
    trail_s : float
        Length of the tip's trail, seconds.
    has_rounds : bool
        An adaptive run: a second lane with the round under the scan state, and a panel with
        the intermediate estimate that chose the current round (title ``estimate``).
    has_uncertainty : bool
        A panel with the reconstruction's posterior std beside it (title ``uncertainty``).

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    import rerun.blueprint as rrb

    overrides = {ENTITY["trail"]: rrb.VisibleTimeRanges(_window(trail_s))}
    if has_samples:
        overrides[ENTITY["samples"]] = rrb.VisibleTimeRanges(_up_to_cursor())
    field = rrb.VisualBounds2D(x_range=[0, shape[1]], y_range=[0, shape[0]])
    replay = rrb.Spatial2DView(origin="/scan", name=titles["replay"], background=(0, 0, 0), overrides=overrides,
                               visual_bounds=field)
    images = [replay, _image_view("specimen", titles["specimen"]),
              _image_view("reconstruction", titles["reconstruction"])]
    if has_uncertainty:
        images.append(_image_view("uncertainty", titles.get("uncertainty", "posterior std σ (nm)")))
    if has_raster:
        images.append(_image_view("raster", titles["raster"]))
    images.append(_image_view("error", titles["error"]))
    if has_rounds:
        images.append(_image_view("estimate", titles.get("estimate", "estimate that chose the round")))
    left = rrb.Grid(*images, rrb.TextDocumentView(origin=ENTITY["report"], name="report"), grid_columns=3)

    win = _window(window_s)

    def series(a, key, title, legend=True):
        origin = ENTITY[key].format(a=a).rsplit("/", 1)[0]
        return rrb.TimeSeriesView(origin=origin, name=title, time_ranges=[win],
                                  plot_legend=rrb.PlotLegend(visible=legend))

    axes = []
    for a, role in (("x", "fast"), ("y", "slow")):
        axes.append(rrb.Vertical(
            series(a, "position", f"{a} ({role} axis): position and setpoint (µm)"),
            rrb.Tabs(series(a, "error_nm", f"{a}: tracking error, setpoint - position (nm)", legend=False),
                     series(a, "disturbance", f"{a}: disturbance estimate (nm)", legend=False), active_tab=0),
            series(a, "u", f"{a}: control u (V)", legend=False),
            series(a, "du", f"{a}: slew Δu per sample, bound ±Δu_max (V)"),
        ))
    state = rrb.StateTimelineView(
        origin=ENTITY["state"].rsplit("/", 1)[0],
        contents=[ENTITY["state"], ENTITY["round"]] if has_rounds else ENTITY["state"],
        name="scan state (move, engage, prescan, scan, tip-up)" + (" and adaptive round" if has_rounds else ""),
        time_view=rrb.TimeAxis(view_range=rrb.TimeRange(start=win.range.start, end=win.range.end)))
    right = rrb.Vertical(state, rrb.Horizontal(*axes), row_shares=[1, 9])
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=[11, 9]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="sim_time", state="collapsed", play_state="following"),
    )
