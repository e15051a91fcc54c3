"""One Rerun recording per imaging run, with a default blueprint.

Entity paths (2-D spaces in pixel coordinates: x = column, y = row):

``/specimen/height``       the specimen (DepthImage, metres)
``/specimen/planned``      the planned targets (line strips for μ-paths/lines, points)
``/specimen/actual``       the stage's measured trajectory over it (decimated)
``/stage/{x,y}/...``       on the ``sim_time`` timeline: ``setpoint``, ``position``,
                           ``error`` (metres), ``u``, ``du``, ``du_max``, ``-du_max``
                           (control V), ``disturbance`` (estimate, metres)
``/images/...``            ``specimen``, ``mask``, ``samples``, ``reconstruction``, ``error``,
                           ``raster`` (the equal-time raster)
``/report``                the run's report (Markdown)

Series are logged as columns (``send_columns``), already decimated by the scan
simulation, so long runs stay small.
"""

from __future__ import annotations

import numpy as np

from .._shared.fileio import atomic_path

__all__ = ["write_recording", "ENTITY_PATHS"]

ENTITY_PATHS = (
    "/specimen/height", "/specimen/planned", "/specimen/actual",
    "/images/specimen", "/images/mask", "/images/samples", "/images/reconstruction", "/images/error",
    "/report",
)


def _blueprint(has_raster):
    import rerun.blueprint as rrb

    images = [rrb.Spatial2DView(origin="/images/reconstruction", name="reconstruction"),
              rrb.Spatial2DView(origin="/images/error", name="error"),
              rrb.Spatial2DView(origin="/images/samples", name="samples"),
              rrb.Spatial2DView(origin="/images/mask", name="mask")]
    if has_raster:
        images.append(rrb.Spatial2DView(origin="/images/raster", name="equal-time raster"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial2DView(origin="/specimen", name="specimen, plan and trajectory"),
                         rrb.TextDocumentView(origin="/report", name="report"), row_shares=[3, 2]),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/stage/x", name="x axis"),
                rrb.TimeSeriesView(origin="/stage/y", name="y axis"),
            ),
            rrb.Grid(*images),
            column_shares=[3, 3, 3],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=False,
    )


def _depth(z):
    import rerun as rr

    return rr.DepthImage(np.nan_to_num(np.asarray(z, np.float32), nan=0.0), meter=1.0, colormap="viridis")


def write_recording(path, specimen_z_m, plan, scan, reconstruction_m, report_md, raster_m=None,
                    du_max_V=None, sensor_m_per_V=5e-6, recording_id=None, max_points=20_000, overwrite=False):
    """Write the run's ``.rrd`` atomically (``afmscan.imaging.write_outputs`` opens a viewer on it).

    Parameters
    ----------
    path : str
        Output ``.rrd`` file.
    specimen_z_m : ndarray
        Specimen on the scan grid, metres.
    plan : ScanPlan
    scan : ScanResult
    reconstruction_m : ndarray
    report_md : str
    raster_m : ndarray, optional
        The equal-time raster image.
    du_max_V : float, optional
        Slew bound drawn on the Δu series.
    sensor_m_per_V : float
        To show the disturbance estimate in metres.
    recording_id : str, optional
        Reproducible id (e.g. from the seed).
    max_points : int
        Largest number of samples per time series (the trajectory is decimated further).
    overwrite : bool
        Replace an existing file.
    """
    with atomic_path(path, overwrite=overwrite) as tmp:
        _record(tmp, specimen_z_m, plan, scan, reconstruction_m, report_md, raster_m, du_max_V,
                sensor_m_per_V, recording_id, max_points)
    return path


def _record(tmp, specimen_z_m, plan, scan, reconstruction_m, report_md, raster_m, du_max_V, sensor_m_per_V,
            recording_id, max_points):
    import rerun as rr

    rec = rr.RecordingStream("afmscan", recording_id=recording_id or "afmscan-run")
    rec.save(tmp, default_blueprint=_blueprint(raster_m is not None))
    dy, dx = plan.pixel_size_m
    z = np.asarray(specimen_z_m)

    rec.log("/specimen/height", _depth(z), static=True)
    segs = plan.segments
    lines = segs[:, 2] > 1
    if np.any(lines):
        strips = [np.array([[c, r], [c + L - 1, r]], np.float32) for r, c, L in segs[lines]]
        rec.log("/specimen/planned", rr.LineStrips2D(strips, colors=[255, 255, 255], radii=0.35), static=True)
    if np.any(~lines):
        pts = segs[~lines][:, [1, 0]].astype(np.float32)
        rec.log("/specimen/planned", rr.Points2D(pts, colors=[255, 255, 255], radii=0.35), static=True)
    traj = scan.trajectory
    n_traj = len(traj["t_s"])
    if n_traj > max_points:          # keep the recording small: a few MB, not 100
        step = -(-n_traj // max_points)
        traj = {k: v[::step] for k, v in traj.items()}
    if len(traj["t_s"]):
        pos = traj["position_m"] / np.array([dx, dy])
        rec.log("/specimen/actual", rr.LineStrips2D([pos.astype(np.float32)], colors=[255, 80, 80], radii=0.2),
                static=True)
        t = traj["t_s"]
        idx = [rr.TimeColumn("sim_time", duration=t)]
        for k, name in enumerate(("x", "y")):
            series = {
                "setpoint": traj["setpoint_m"][:, k], "position": traj["position_m"][:, k],
                "error": traj["setpoint_m"][:, k] - traj["position_m"][:, k],
                "u": traj["u_V"][:, k], "du": traj["du_V"][:, k],
                "disturbance": traj["dhat_V"][:, k] * sensor_m_per_V,
            }
            if du_max_V is not None:
                series["du_max"] = np.full(len(t), du_max_V)
                series["-du_max"] = np.full(len(t), -du_max_V)
            for sname, values in series.items():
                ent = f"/stage/{name}/{sname}"
                rec.log(ent, rr.SeriesLines(names=f"{name} {sname}"), static=True)
                rec.send_columns(ent, indexes=idx, columns=rr.Scalars.columns(scalars=np.asarray(values, float)))
    mask = plan.mask.astype(np.uint8) * 255
    sampled = np.full(z.shape, np.nan)
    s = scan.samples
    if len(s["row"]):
        ri = np.clip(np.rint(s["row"]).astype(int), 0, z.shape[0] - 1)
        ci = np.clip(np.rint(s["col"]).astype(int), 0, z.shape[1] - 1)
        sampled[ri, ci] = s["height_m"]
    rec.log("/images/specimen", _depth(z), static=True)
    rec.log("/images/mask", rr.Image(mask), static=True)
    rec.log("/images/samples", _depth(np.where(np.isnan(sampled), np.nanmin(z), sampled)), static=True)
    rec.log("/images/reconstruction", _depth(reconstruction_m), static=True)
    rec.log("/images/error", _depth(np.abs(np.asarray(reconstruction_m) - z)), static=True)
    if raster_m is not None:
        rec.log("/images/raster", _depth(raster_m), static=True)
    rec.log("/report", rr.TextDocument(report_md, media_type=rr.MediaType.MARKDOWN), static=True)
    rec.flush()
    rec.disconnect()
