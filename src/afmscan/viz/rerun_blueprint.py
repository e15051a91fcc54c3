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

The viewer opens at the start of the run and plays it (looping), at a speed that replays
the whole run in about :data:`REPLAY_S` seconds (real time for shorter runs). Non-square
pixels are drawn with their true aspect: each image is logged in pixels under a static
scale (:func:`pixel_scale`) and its view looks at it from the parent entity, so the
transform applies. Panel titles are short (they must fit a 1600 px wide window) and
name their unit.

The entity paths (``ENTITY``) are the recording's contract with this layout.
"""

from __future__ import annotations

from ._lazy import rerun_blueprint

__all__ = ["ENTITY", "STATE_COLOURS", "ROUND_COLOURS", "REPLAY_S", "TITLE_CHARS", "run_blueprint", "pixel_scale",
           "playback_speed"]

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

#: the whole run replays in about this many seconds of real time (never faster than real time needs)
REPLAY_S = 60.0

#: longest title of an image panel / a time-series panel that shows whole at 1600 px wide
#: (from 1600x900 screenshots of the layout: about 28 and 40 characters of room)
TITLE_CHARS = {"image": 26, "series": 36}


def pixel_scale(pixel_size_m):
    """The (x, y) scale that draws a pixel of ``(dy, dx)`` metres with its true aspect.

    The smaller side stays 1 (the pixel coordinates of the data are unchanged for square
    pixels), the other is its ratio to it.

    Examples
    --------
    >>> pixel_scale((2e-9, 1e-9))       # pixels twice as tall as wide (256 lines x 512 points, square area)
    (1.0, 2.0)
    >>> pixel_scale((5e-9, 5e-9))
    (1.0, 1.0)
    """
    dy, dx = (float(v) for v in pixel_size_m)
    if not (dy > 0 and dx > 0):
        raise ValueError(f"pixel size must be positive, got {pixel_size_m!r}")
    m = min(dx, dy)
    return (dx / m, dy / m)


def playback_speed(duration_s, replay_s=REPLAY_S):
    """The time panel's playback speed: the run in about ``replay_s`` seconds, at least real time.

    Examples
    --------
    >>> playback_speed(7.5), playback_speed(300.0)
    (1.0, 5.0)
    """
    d = float(duration_s)
    return max(1.0, d / float(replay_s)) if d > 0 else 1.0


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


#: the time series' panel titles (``{a}`` the axis, ``{role}`` fast or slow): short, with the unit; the
#: error is the tracking error, setpoint - position; the error and the disturbance share a panel as tabs
SERIES_TITLES = {
    "position": "{a} ({role}): position, setpoint (µm)",
    "error_nm": "{a}: error (nm)",
    "disturbance": "{a}: disturbance (nm)",
    "u": "{a}: control u (V)",
    "du": "{a}: slew Δu, bound ±Δu_max (V)",
}


def _window(seconds):
    """The last ``seconds`` of ``sim_time`` up to the time cursor."""
    rrb = rerun_blueprint()
    return rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.cursor_relative(seconds=-seconds),
                                end=rrb.TimeRangeBoundary.cursor_relative())


def _up_to_cursor():
    rrb = rerun_blueprint()
    return rrb.VisibleTimeRange("sim_time", start=rrb.TimeRangeBoundary.infinite(),
                                end=rrb.TimeRangeBoundary.cursor_relative())


def _image_view(key, title):
    rrb = rerun_blueprint()
    path = ENTITY[key]                 # seen from its parent, so the image's pixel scale applies
    return rrb.Spatial2DView(origin=path.rsplit("/", 1)[0], contents=[path], name=title, background=(0, 0, 0))


def run_blueprint(titles, shape, has_raster=True, has_samples=True, window_s=0.15, trail_s=0.03, has_rounds=False,
                  has_uncertainty=False, scale=(1.0, 1.0), duration_s=0.0):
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
    scale : (float, float)
        The (x, y) scale of a pixel (:func:`pixel_scale`): the replay's field is
        ``shape`` scaled by it.
    duration_s : float
        The run's length on ``sim_time``, for the playback speed (:func:`playback_speed`).

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    rrb = rerun_blueprint()
    overrides = {ENTITY["trail"]: rrb.VisibleTimeRanges(_window(trail_s))}
    if has_samples:
        overrides[ENTITY["samples"]] = rrb.VisibleTimeRanges(_up_to_cursor())
    field = rrb.VisualBounds2D(x_range=[0, shape[1] * scale[0]], y_range=[0, shape[0] * scale[1]])
    replay = rrb.Spatial2DView(origin="/scan", name=titles["replay"], background=(0, 0, 0), overrides=overrides,
                               visual_bounds=field)
    images = [replay, _image_view("specimen", titles["specimen"]),
              _image_view("reconstruction", titles["reconstruction"])]
    if has_uncertainty:
        images.append(_image_view("uncertainty", titles.get("uncertainty", "std σ (nm)")))
    if has_raster:
        images.append(_image_view("raster", titles["raster"]))
    images.append(_image_view("error", titles["error"]))
    if has_rounds:
        images.append(_image_view("estimate", titles.get("estimate", "round's estimate (nm)")))
    left = rrb.Grid(*images, rrb.TextDocumentView(origin=ENTITY["report"], name="report"), grid_columns=3)

    win = _window(window_s)

    def series(a, key, title, legend=True):
        origin = ENTITY[key].format(a=a).rsplit("/", 1)[0]
        return rrb.TimeSeriesView(origin=origin, name=title, time_ranges=[win],
                                  plot_legend=rrb.PlotLegend(visible=legend))

    axes = []
    for a, role in (("x", "fast"), ("y", "slow")):
        axes.append(rrb.Vertical(
            series(a, "position", SERIES_TITLES["position"].format(a=a, role=role)),
            rrb.Tabs(series(a, "error_nm", SERIES_TITLES["error_nm"].format(a=a), legend=False),
                     series(a, "disturbance", SERIES_TITLES["disturbance"].format(a=a), legend=False), active_tab=0),
            series(a, "u", SERIES_TITLES["u"].format(a=a), legend=False),
            series(a, "du", SERIES_TITLES["du"].format(a=a)),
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
        # from the start, playing, looping: the cursor starts at the timeline's beginning when playing
        rrb.TimePanel(timeline="sim_time", state="collapsed", play_state="playing", loop_mode="all",
                      playback_speed=playback_speed(duration_s)),
    )
