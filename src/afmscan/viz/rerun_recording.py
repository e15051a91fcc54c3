"""One Rerun recording per imaging run, replayable on the ``sim_time`` timeline.

What is logged (paths in :data:`afmscan.viz.rerun_blueprint.ENTITY`; 2-D spaces in pixel
coordinates, pixel ``(row, col)`` covering ``[col, col + 1] x [row, row + 1]``, under a static
``Transform3D`` scale on each image and on the replay's subtrees (:data:`ASPECT_ENTITIES`;
logged only for non-square pixels) that draws them
with their true aspect, see :func:`afmscan.viz.rerun_blueprint.pixel_scale`):

* static: the specimen, the reconstruction, the equal-time raster and
  ``|reconstruction - specimen|`` as depth images in nm, all with one colormap and one
  value range set explicitly (the specimen's heights; the error on the same span from 0);
  the planned path (μ-paths or points, and the moves between them, dimmed); the report;
* with an uncertainty map (``--recon gmrf``): the posterior std σ beside the reconstruction,
  same pixel geometry, on its own scale (inferno, 0 … max σ, nm);
* an adaptive run: the planned μ-paths coloured by round; on ``sim_time`` the round (a lane
  of its own) and, from each round's start, the intermediate estimate that chose it;
* on ``sim_time``: the scan state at each change; the tip (measured position, labelled
  with the state) and its trail; the measured pixels as increments (each pixel once, at
  the time it was measured, coloured on the images' scale), which the blueprint
  accumulates up to the time cursor; per axis position and setpoint (µm), tracking error
  and disturbance estimate (nm), u and Δu with ±Δu_max (V).

Size: the scan simulation already keeps at most about 200 000 trajectory samples; of
those the recording keeps (:func:`keep_indices`) the first and last sample of every state,
the moves and engages (where the stage accelerates and settles) every 0.16 ms, and the
rest every 1 ms or more, up to ``max_points`` per series; piecewise-linear series
(setpoint, ±Δu_max) keep only their corners plus one sample every ``window_s / 8``.
"""

from __future__ import annotations

import numpy as np

from .._shared.fileio import atomic_path
from ._lazy import rerun
from .rerun_blueprint import ENTITY, ROUND_COLOURS, STATE_COLOURS, TITLE_CHARS, pixel_scale, run_blueprint

__all__ = ["write_recording", "ENTITY", "ASPECT_ENTITIES", "keep_indices", "uncertainty_range_nm"]

#: the entities under the pixel-aspect scale (images, and the replay's subtrees)
ASPECT_ENTITIES = ("specimen", "reconstruction", "uncertainty", "raster", "error", "estimate", "plan", "tip", "trail",
                   "samples")

_COLOURS = {"position": (80, 160, 255), "setpoint": (235, 235, 235), "error_nm": (255, 150, 60),
            "disturbance": (200, 120, 255), "u": (90, 210, 120), "du": (190, 130, 255), "du_max": (255, 80, 80),
            "-du_max": (255, 80, 80)}


def keep_indices(t_s, state, budget, dense_states=(0, 1), dense_dt_s=1.6e-4, sparse_dt_s=1e-3):
    """Indices of the trajectory samples a recording keeps (sorted, unique).

    Parameters
    ----------
    t_s : ndarray
        Sample times (evenly spaced), seconds.
    state : ndarray of int
        State code per sample.
    budget : int
        Largest number of indices returned.
    dense_states : tuple of int
        Codes kept at the fine spacing (default the moves and engages, where the stage
        accelerates and settles).
    dense_dt_s, sparse_dt_s : float
        Spacing kept in the dense states and elsewhere (at least; wider if the budget
        needs it).

    Returns
    -------
    ndarray of int
        The first and last sample of every run of one state, the dense states every
        ``dense_dt_s``, and an even stride through the rest; if the dense part alone would
        take more than half the budget, an even stride through everything.
    """
    n = len(state)
    state = np.asarray(state)
    t_s = np.asarray(t_s, float)
    dt = float(np.median(np.diff(t_s))) if n > 1 else 1.0
    edges = np.flatnonzero(np.diff(state) != 0)
    ends = np.unique(np.r_[0, edges, edges + 1, n - 1]) if n else np.zeros(0, np.int64)
    dense = np.flatnonzero(np.isin(state, dense_states))[::max(1, int(round(dense_dt_s / dt)))]
    base = np.union1d(ends, dense)
    if len(base) > budget // 2:            # the dense part alone would take the budget
        return np.unique(np.linspace(0, n - 1, min(n, budget)).astype(np.int64))
    rest = np.setdiff1d(np.arange(n), base, assume_unique=True)
    step = max(1, -(-len(rest) // max(1, budget - len(base))), int(round(sparse_dt_s / dt)))
    return np.union1d(base, rest[::step])


def _corners(t, values, every_s):
    """Samples that draw a piecewise-linear series exactly: its corners, plus a sample every ``every_s``."""
    n = len(t)
    if n <= 2:
        return np.arange(n)
    v = np.asarray(values, float)
    d2 = np.abs(np.diff(v, 2))
    corner = np.flatnonzero(d2 > 1e-9 * max(1e-300, np.max(np.abs(v)))) + 1
    grid = np.searchsorted(t, np.arange(t[0], t[-1], every_s))
    return np.unique(np.r_[0, corner, grid, n - 1])


def _depth_nm(z_m, lo_nm, hi_nm, colormap="viridis"):
    rr = rerun()
    z = np.nan_to_num(np.asarray(z_m, np.float64) * 1e9, nan=lo_nm).astype(np.float32)
    return rr.DepthImage(z, meter=1e9, colormap=colormap, depth_range=[lo_nm, hi_nm])


def uncertainty_range_nm(std_m):
    """The uncertainty panel's value range, nm: 0 to the largest σ (1 nm if σ is 0 everywhere)."""
    hi = float(np.max(std_m)) * 1e9 if np.size(std_m) else 0.0
    return [0.0, hi if hi > 0 else 1.0]


#: Matplotlib's viridis table (256 RGB entries, as matplotlib's ``colormaps["viridis"](x) * 255``
#: truncated to bytes), kept here so that the samples drawn on the replay have exactly the
#: viewer's viridis without importing matplotlib (about a second) for one colour map; a test
#: checks it against matplotlib.
_VIRIDIS = np.frombuffer(bytes.fromhex(
    "44015444025544035745055845065a45085b46095c460b5e460c5f460e61470f62471163471265471466471567471669"
    "47186a48196b481a6c481c6e481d6f481e70482071482172482273482374472575472676472777472878472a79472b7a"
    "472c7b462d7c462f7c46307d46317e45327f45347f453580453681443781443982433a83433b83433c84423d84423e85"
    "4240854141864142864043874044873f45873f47883e48883e49893d4a893d4b893d4c893c4d8a3c4e8a3b508a3b518a"
    "3a528b3a538b39548b39558b38568b38578c37588c37598c365a8c365b8c355c8c355d8c345e8d345f8d33608d33618d"
    "32628d32638d31648d31658d31668d30678d30688d2f698d2f6a8d2e6b8e2e6c8e2e6d8e2d6e8e2d6f8e2c708e2c718e"
    "2c728e2b738e2b748e2a758e2a768e2a778e29788e29798e287a8e287a8e287b8e277c8e277d8e277e8e267f8e26808e"
    "26818e25828e25838d24848d24858d24868d23878d23888d23898d22898d228a8d228b8d218c8d218d8c218e8c208f8c"
    "20908c20918c1f928c1f938b1f948b1f958b1f968b1e978a1e988a1e998a1e998a1e9a891e9b891e9c891e9d881e9e88"
    "1e9f881ea0871fa1871fa2861fa38620a48520a58521a68521a78422a78423a88323a98224aa8225ab8126ac8127ad80"
    "28ae7f29af7f2ab07e2bb17d2cb17d2eb27c2fb37b30b47a32b57a33b67935b77836b87738b97639b9763bba753dbb74"
    "3ebc7340bd7242be7144be7045bf6f47c06e49c16d4bc26c4dc26b4fc36951c46853c56755c66657c66559c7645bc862"
    "5ec96160c96062ca5f64cb5d67cc5c69cc5b6bcd596dce5870ce5672cf5574d05477d05279d1517cd24f7ed24e81d34c"
    "83d34b86d44988d5478bd5468dd64490d64392d74195d73f97d83e9ad83c9dd93a9fd938a2da37a5da35a7db33aadb32"
    "addc30afdc2eb2dd2cb5dd2bb7dd29bade27bdde26bfdf24c2df22c5df21c7e01fcae01ecde01dcfe11cd2e11bd4e11a"
    "d7e219dae218dce218dfe318e1e318e4e318e7e419e9e419ece41aeee51bf1e51cf3e51ef6e61ff8e621fae622fde724"
), np.uint8).reshape(256, 3)


def _viridis_rgb(values_nm, lo_nm, hi_nm):
    """The viewer's viridis on the images' value range, as RGB bytes (matplotlib's indexing)."""
    x = np.clip((np.asarray(values_nm, float) - lo_nm) / max(hi_nm - lo_nm, 1e-30), 0.0, 1.0)
    return _VIRIDIS[np.minimum((x * 256).astype(np.int64), 255)]


def write_recording(path, specimen_z_m, plan, scan, reconstruction_m, report_md, raster_m=None,
                    du_max_V=None, sensor_m_per_V=5e-6, recording_id=None, max_points=40_000,
                    state_names=None, titles=None, window_s=0.15, trail_s=0.03, overwrite=False,
                    uncertainty_m=None):
    """Write the run's ``.rrd`` atomically, with its default blueprint.

    Parameters
    ----------
    path : str
        Output ``.rrd`` file.
    specimen_z_m : ndarray
        Specimen on the scan grid, metres.
    plan : ScanPlan
    scan : ScanResult
        Its ``trajectory`` (with ``state``, codes into ``state_names``) and ``samples``.
    reconstruction_m : ndarray
    report_md : str
    raster_m : ndarray, optional
        The equal-time raster image.
    du_max_V : float, optional
        Slew bound drawn on the Δu series.
    sensor_m_per_V : float
        To show the disturbance estimate (sensor volts) in nm.
    recording_id : str, optional
        Reproducible id (e.g. from the seed).
    max_points : int
        Largest number of samples per time series (see the module docstring).
    state_names : sequence of str, optional
        Name of each state code (the caller passes ``afmscan.sim.scan.STATES``; default the
        codes as text). The states named ``move`` and ``engage`` are kept densest.
    titles : dict, optional
        Extra text for the image panels' titles (``reconstruction``, ``raster``), e.g. their
        PSNR.
    window_s, trail_s : float
        The time series' moving window and the tip's trail, seconds.
    overwrite : bool
        Replace an existing file.
    uncertainty_m : ndarray, optional
        The reconstruction's per-pixel posterior std (metres, its shape): logged beside it
        (``ENTITY["uncertainty"]``) on its own scale; ``titles["uncertainty"]`` is added to its
        panel's title.
    """
    with atomic_path(path, overwrite=overwrite) as tmp:
        _record(tmp, specimen_z_m, plan, scan, reconstruction_m, report_md, raster_m, du_max_V, sensor_m_per_V,
                recording_id, int(max_points), state_names, titles or {}, float(window_s), float(trail_s),
                uncertainty_m)
    return path


def _fit(*candidates, n=TITLE_CHARS["image"]):
    """The first candidate title of at most ``n`` characters (the last one cut with … if none fits)."""
    for c in candidates:
        if len(c) <= n:
            return c
    return candidates[-1][: n - 1] + "…"


def _titles(extra, lo, hi, sd_range=None):
    """The image panels' titles: short enough to show whole at 1600 px wide, each with its unit.

    ``extra`` adds a few words by key (e.g. the method and PSNR, the calibration of σ); where
    title and words are too long, "PSNR " and then the panel's own name are left out.
    """
    def more(key, name, sep=" · ", short=None):
        if key not in extra:
            return name
        e = str(extra[key])
        names = (name,) if short is None else (name, short)
        return _fit(*[f"{n}{sep}{x}" for n in names for x in (e, e.replace("PSNR ", ""))], e, e.replace("PSNR ", ""))

    out = {} if sd_range is None else {"uncertainty": more("uncertainty", f"σ 0…{sd_range[1]:.2g} nm")}
    return out | {
        "replay": "replay: tip, samples",
        "specimen": f"specimen {lo:.3g}…{hi:.3g} nm",
        "reconstruction": more("reconstruction", "recon", " ") if "reconstruction" in extra else "recon (nm)",
        "raster": more("raster", "raster") if "raster" in extra else "raster (nm)",
        "error": f"|error| 0…{hi - lo:.3g} nm",
        "estimate": more("estimate", "round's estimate", short="estimate"),
    }


def _record(tmp, specimen_z_m, plan, scan, reconstruction_m, report_md, raster_m, du_max_V, sensor_m_per_V,
            recording_id, max_points, state_names, extra, window_s, trail_s, uncertainty_m=None):
    rr = rerun()
    z = np.asarray(specimen_z_m, float)
    lo, hi = float(np.min(z)) * 1e9, float(np.max(z)) * 1e9
    if hi <= lo:
        hi = lo + 1.0
    s = scan.samples
    n_samples = len(s["row"])
    rec = rr.RecordingStream("afmscan", recording_id=recording_id or "afmscan-run")
    rounds = getattr(plan, "rounds", None)
    adaptive = rounds is not None and "records" in rounds
    sd_range = None if uncertainty_m is None else uncertainty_range_nm(uncertainty_m)
    scale = pixel_scale(plan.pixel_size_m)
    t_traj = np.asarray(scan.trajectory.get("t_s", ()), float)
    duration_s = max(float(t_traj[-1]) if len(t_traj) else 0.0, float(np.max(s["t_s"])) if n_samples else 0.0)
    rec.save(tmp, default_blueprint=run_blueprint(_titles(extra, lo, hi, sd_range), z.shape, raster_m is not None,
                                                  n_samples > 0, window_s, trail_s, has_rounds=adaptive,
                                                  has_uncertainty=uncertainty_m is not None, scale=scale,
                                                  duration_s=duration_s))
    # true aspect: everything 2-D is logged in pixels, under one static scale per subtree (non-square pixels)
    if scale != (1.0, 1.0):
        xform = rr.Transform3D(scale=[scale[0], scale[1], 1.0])
        absent = {"uncertainty": uncertainty_m is None, "raster": raster_m is None, "estimate": not adaptive,
                  "samples": not n_samples}
        for key in ASPECT_ENTITIES:
            if not absent.get(key, False):
                rec.log(ENTITY[key], xform, static=True)

    # -- the images: one colormap, one value range
    rec.log(ENTITY["specimen"], _depth_nm(z, lo, hi), static=True)
    rec.log(ENTITY["reconstruction"], _depth_nm(reconstruction_m, lo, hi), static=True)
    if uncertainty_m is not None:
        if np.shape(uncertainty_m) != np.shape(reconstruction_m):
            raise ValueError(f"uncertainty_m has shape {np.shape(uncertainty_m)}, the reconstruction "
                             f"{np.shape(reconstruction_m)}")
        rec.log(ENTITY["uncertainty"], _depth_nm(uncertainty_m, *sd_range, colormap="inferno"), static=True)
    if raster_m is not None:
        rec.log(ENTITY["raster"], _depth_nm(raster_m, lo, hi), static=True)
    rec.log(ENTITY["error"], _depth_nm(np.abs(np.asarray(reconstruction_m) - z), 0.0, hi - lo), static=True)
    rec.log(ENTITY["report"], rr.TextDocument(report_md, media_type=rr.MediaType.MARKDOWN), static=True)

    # -- the planned path, dimmed: μ-paths (or points) and the moves between them
    segs = plan.segments
    h, w = z.shape
    if len(segs):
        a = np.column_stack([segs[:, 1] + 0.5, segs[:, 0] + 0.5]).astype(np.float32)
        b = np.column_stack([segs[:, 1] + segs[:, 2] - 0.5, segs[:, 0] + 0.5]).astype(np.float32)
        path = np.empty((2 * len(segs), 2), np.float32)
        path[0::2], path[1::2] = a, b
        rec.log(f"{ENTITY['plan']}/moves", rr.LineStrips2D([path], colors=[(255, 255, 255, 14)], radii=-0.4,
                                                           draw_order=1.0), static=True)
        lines = segs[:, 2] > 1
        if rounds is not None and np.all(lines):             # adaptive: the μ-paths coloured by round
            rk = np.asarray(rounds["round_of_target"], np.int64)
            pal = np.array(ROUND_COLOURS, np.uint8)[rk % len(ROUND_COLOURS)]
            rec.log(f"{ENTITY['plan']}/targets",
                    rr.LineStrips2D(np.stack([a, b], axis=1), colors=np.column_stack([pal, np.full(len(pal), 140, np.uint8)]),
                                    radii=0.5, draw_order=2.0), static=True)
        elif np.any(lines):
            rec.log(f"{ENTITY['plan']}/targets",
                    rr.LineStrips2D(np.stack([a[lines], b[lines]], axis=1), colors=[(255, 255, 255, 45)],
                                    radii=0.5, draw_order=2.0), static=True)
        if np.any(~lines):
            rec.log(f"{ENTITY['plan']}/targets", rr.Points2D(a[~lines], colors=[(255, 255, 255, 70)], radii=0.5,
                                                             draw_order=2.0), static=True)
    elif getattr(plan, "continuous", False):        # a continuous path: its reference, decimated
        ref = np.asarray(plan.positions_m, float)
        dy_m, dx_m = plan.pixel_size_m
        step = max(1, -(-len(ref) // max_points))
        pts = (ref[::step] / np.array([dx_m, dy_m]) + 0.5).astype(np.float32)
        rec.log(f"{ENTITY['plan']}/path", rr.LineStrips2D([pts], colors=[(255, 255, 255, 45)], radii=-0.6,
                                                          draw_order=1.0), static=True)
    # a frame so the replay shows the whole field even before anything is measured
    rec.log(f"{ENTITY['plan']}/field", rr.LineStrips2D([[[0, 0], [w, 0], [w, h], [0, h], [0, 0]]],
                                                       colors=[(120, 120, 120)], radii=-0.5), static=True)

    # -- the measured pixels, appearing when they are measured (increments of <= 5 ms)
    if n_samples:
        order = np.argsort(s["t_s"], kind="stable")
        t_px = np.asarray(s["t_s"], float)[order]
        pos = np.column_stack([np.asarray(s["col"], float)[order], np.asarray(s["row"], float)[order]])
        pos = np.clip(np.rint(pos), 0, [w - 1, h - 1]) + 0.5            # the pixel the sample was put in
        col = _viridis_rgb(np.asarray(s["height_m"], float)[order] * 1e9, lo, hi)
        bins = np.floor(t_px / 5e-3).astype(np.int64)
        starts = np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])
        lengths = np.diff(np.r_[starts, len(t_px)])
        rec.send_columns(
            ENTITY["samples"], indexes=[rr.TimeColumn("sim_time", duration=t_px[starts + lengths - 1])],
            columns=rr.Points2D.columns(positions=pos.astype(np.float32), colors=col,
                                        radii=np.full(len(pos), 0.8, np.float32)).partition(lengths))

    traj = scan.trajectory
    t_all = np.asarray(traj["t_s"], float)
    if not len(t_all):
        rec.flush()
        rec.disconnect()
        return
    n_all = len(t_all)
    codes = np.asarray(traj.get("state", np.zeros(n_all, np.int8)), np.int64)
    names = list(state_names) if state_names is not None else [str(c) for c in range(int(codes.max()) + 1)]
    dense = tuple(i for i, nm in enumerate(names) if nm in ("move", "engage"))
    keep = keep_indices(t_all, codes, max_points, dense)
    dy, dx = plan.pixel_size_m

    # -- the scan state at each change
    change = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
    rec.log(ENTITY["state"], rr.StateConfiguration(
        values=names, labels=names, colors=[STATE_COLOURS.get(nm, (200, 200, 200)) for nm in names]), static=True)
    rec.send_columns(ENTITY["state"], indexes=[rr.TimeColumn("sim_time", duration=t_all[change])],
                     columns=rr.StateChange.columns(state=[names[c] for c in codes[change]]))

    # -- an adaptive run: the round on a lane of its own, and the estimate that chose each round
    if adaptive and "round" in traj:
        rcode = np.asarray(traj["round"], np.int64)
        n_r = len(rounds["records"])
        rnames = [f"round {k + 1}" for k in range(n_r)]
        rec.log(ENTITY["round"], rr.StateConfiguration(
            values=rnames, labels=rnames, colors=[ROUND_COLOURS[k % len(ROUND_COLOURS)] for k in range(n_r)]),
            static=True)
        rchange = np.flatnonzero(np.r_[True, rcode[1:] != rcode[:-1]])
        rec.send_columns(ENTITY["round"], indexes=[rr.TimeColumn("sim_time", duration=t_all[rchange])],
                         columns=rr.StateChange.columns(state=[rnames[c] for c in rcode[rchange]]))
        for rd, est in zip(rounds["records"], rounds.get("estimates") or []):
            if est is not None:
                rec.set_time("sim_time", duration=float(rd["t_start_s"]))
                rec.log(ENTITY["estimate"], _depth_nm(est, lo, hi))

    # -- the tip and its trail (measured position, pixel coordinates)
    t = t_all[keep]
    tip = (np.asarray(traj["position_m"], float)[keep] / np.array([dx, dy]) + 0.5).astype(np.float32)
    idx = [rr.TimeColumn("sim_time", duration=t)]
    tip_state = codes[keep]
    rec.log(ENTITY["tip"], rr.Points2D.from_fields(radii=-5.0, show_labels=True, draw_order=10.0), static=True)
    rec.send_columns(ENTITY["tip"], indexes=idx, columns=rr.Points2D.columns(
        positions=tip, labels=[names[c] for c in tip_state],
        colors=np.array([STATE_COLOURS.get(names[c], (255, 255, 255)) for c in range(len(names))],
                        np.uint8)[tip_state]))
    rec.log(ENTITY["trail"], rr.Points2D.from_fields(radii=-1.5, colors=[(255, 60, 60)], draw_order=9.0),
            static=True)
    rec.send_columns(ENTITY["trail"], indexes=idx, columns=rr.Points2D.columns(positions=tip))

    # -- the series, in the units of their panels
    every = window_s / 8
    for k, a in enumerate(("x", "y")):
        sp_all = np.asarray(traj["setpoint_m"], float)[:, k]
        c = _corners(t_all, sp_all, every)
        _series(rec, ENTITY["setpoint"].format(a=a), "setpoint", t_all[c], sp_all[c] * 1e6, width=1.5)
        pos_m = np.asarray(traj["position_m"], float)[keep, k]
        _series(rec, ENTITY["position"].format(a=a), "position", t, pos_m * 1e6)
        _series(rec, ENTITY["error_nm"].format(a=a), "error_nm", t, (sp_all[keep] - pos_m) * 1e9)
        _series(rec, ENTITY["disturbance"].format(a=a), "disturbance", t,
                np.asarray(traj["dhat_V"], float)[keep, k] * sensor_m_per_V * 1e9)
        _series(rec, ENTITY["u"].format(a=a), "u", t, np.asarray(traj["u_V"], float)[keep, k])
        _series(rec, ENTITY["du"].format(a=a), "du", t, np.asarray(traj["du_V"], float)[keep, k], name="Δu")
        if du_max_V is not None:
            g = _corners(t_all, np.zeros(n_all), every)
            _series(rec, ENTITY["du_max"].format(a=a), "du_max", t_all[g], np.full(len(g), du_max_V), name="+Δu_max")
            _series(rec, ENTITY["-du_max"].format(a=a), "-du_max", t_all[g], np.full(len(g), -du_max_V),
                    name="−Δu_max")
    rec.flush()
    rec.disconnect()


def _series(rec, entity, key, t, values, name=None, width=1.0):
    rr = rerun()
    rec.log(entity, rr.SeriesLines(names=name or key.replace("_nm", ""), colors=[_COLOURS[key]], widths=width),
            static=True)
    rec.send_columns(entity, indexes=[rr.TimeColumn("sim_time", duration=np.asarray(t, float))],
                     columns=rr.Scalars.columns(scalars=np.asarray(values, float)))
