"""The raster baseline on the same closed-loop stage.

Each line is a trace (left to right at constant speed, recorded) and a retrace (back, not
recorded) in one line period ``1 / line_rate_Hz``; the slow axis moves to the next row
during the retrace. The controller tracks that triangle wave as it tracks everything
else, so a fast raster shows the lag and ringing that a real one does: the image is built
from the positions the sensor reported, heights from where the stage really was, seen
through the z loop's finite bandwidth (:mod:`afmscan.sim.z_feedback`).
Raster time is ``rows / line_rate_Hz``. The triangle wave is known in advance, so it is fed
with the preview and lead of :mod:`afmscan.sim.reference_feed` like a continuous path (the
fast-axis tracking error is measured against the triangle itself).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .._shared.errors import InputError
from .closed_loop import run_arrays
from ..stage.disturbance_stream import DisturbanceStream
from .packing import initial_state, pack_loop
from .reference_feed import ReferenceFeed, feed_window
from .scan import STATES
from .specimens import tip_dilate
from .z_errors import IDEAL, ZErrorStreams
from .z_feedback import z_follow
from .progress import scan_bar
from .sim_budget import check_line_rate, check_scan_budget, seconds_per_sample

__all__ = ["RasterResult", "simulate_raster", "raster_time_s"]

SCAN_STATE = STATES.index("scan")


def raster_time_s(rows, line_rate_Hz):
    """Time of a full raster: one line per period."""
    if not line_rate_Hz > 0:
        raise InputError("the line rate must be positive")
    return rows / line_rate_Hz


@dataclass(frozen=True)
class RasterResult:
    """Image of a simulated raster (metres) and its bookkeeping.

    Attributes
    ----------
    image_m : ndarray (rows, cols)
        Mean height of the trace samples that the sensor placed in each pixel; pixels no
        sample reached are filled by interpolation along their row.
    time_s : float
    line_rate_Hz : float
    unfilled_fraction : float
        Fraction of pixels that no sample reached.
    tracking_error_rms_m : float
        RMS of setpoint minus measured position along the traces (fast axis).
    trajectory : dict
        Decimated ``t_s``, ``setpoint_m``, ``position_m``, ``u_V``, ``du_V``, ``dhat_V``, ``active`` and
        ``state`` (always the index of ``"scan"`` in :data:`afmscan.sim.scan.STATES`).
    feed : dict or None
        How the triangle wave was fed (:meth:`afmscan.sim.reference_feed.ReferenceFeed.summary`).
    """

    image_m: np.ndarray = field(repr=False)
    time_s: float
    line_rate_Hz: float
    unfilled_fraction: float
    tracking_error_rms_m: float
    trajectory: dict = field(repr=False)
    feed: dict | None = None


def _fill_rows(img, count):
    out = img.copy()
    cols = np.arange(img.shape[1])
    for r in range(img.shape[0]):
        ok = count[r] > 0
        if ok.all():
            continue
        if ok.any():
            out[r, ~ok] = np.interp(cols[~ok], cols[ok], img[r, ok])
        else:
            out[r] = np.nan
    if np.isnan(out).any():   # whole rows missed: copy the nearest measured row
        good = np.flatnonzero(~np.isnan(out[:, 0]))
        for r in np.flatnonzero(np.isnan(out[:, 0])):
            out[r] = out[good[np.argmin(np.abs(good - r))]]
    return out


def simulate_raster(specimen_z_m, size_m, controller, truth, line_rate_Hz=1.0, kind="mpc", seed=0,
                    height_noise_m_rms=0.1e-9, decimate=None, progress=False, z_bandwidth_Hz=1000.0,
                    cancel=None, z_descent_max_m_per_s=None, feed=None, z_errors=None, line_errors=False):
    """Simulate a full raster of ``specimen_z_m`` (rows x cols pixels over ``size_m``).

    Parameters
    ----------
    specimen_z_m : ndarray
    size_m : (float, float)
        Physical (width, height).
    controller, truth :
        As for :func:`afmscan.sim.scan.simulate_scan`.
    line_rate_Hz : float
        Lines per second (trace plus retrace).
    z_bandwidth_Hz : float
        Bandwidth of the z loop (see :mod:`afmscan.sim.z_feedback`).
    z_descent_max_m_per_s : float, optional
        The z loop's fastest fall, m/s (amplitude-modulation parachuting; None: a linear loop).
    cancel : threading.Event, optional
        Checked between groups of lines (a few tens of ms apart); once set, the simulation
        stops and returns None (the raster runs in a thread beside the reconstruction, which
        may fail or be interrupted).
    feed : ReferenceFeed, optional
        Preview and lead of the triangle wave (default ``ReferenceFeed()``: neither).
    z_errors : ZErrors, optional
        The instrument's height errors (:mod:`afmscan.sim.z_errors`): tip, coloured noise (over
        every sample of the line period, so that it decorrelates during the retrace as it does),
        z drift; with ``line_errors`` also the per-path tilt, engage transient and xy offset on
        each trace (an instrument that lifts the tip between lines). Default none.

    Returns
    -------
    RasterResult, or None if cancelled
    """
    feed = ReferenceFeed() if feed is None else feed
    z = np.asarray(specimen_z_m, float)
    h, w = z.shape
    if not line_rate_Hz > 0:
        raise InputError("the line rate must be positive")
    model = controller.model
    Ts, m_per_V = model.Ts_s, model.sensor_m_per_V
    dx, dy = size_m[0] / w, size_m[1] / h

    check_line_rate(line_rate_Hz, w, Ts, "the raster line rate")
    check_scan_budget(h / line_rate_Hz / Ts, 1.0 / line_rate_Hz / Ts,
                      f"a raster of {h} lines at {line_rate_Hz:g} Hz ({h / line_rate_Hz:.3g} s simulated)",
                      seconds_per_sample(controller.config if kind == "mpc" else None))
    n_line = int(round(1.0 / line_rate_Hz / Ts))
    n_tr = n_line // 2
    if n_tr < 2:
        raise InputError(f"line rate {line_rate_Hz:g} Hz leaves fewer than 2 samples per trace")
    arrays = pack_loop(controller, truth, kind)
    state = initial_state(arrays)
    lead = feed.lead_samples(controller)
    look = int(controller.config.horizon) if feed.preview else 0
    n_next = int(np.ceil(np.max(lead, initial=0.0))) + look + 2     # samples of the next lines the feed reads
    stream = DisturbanceStream(truth, seed, True)
    rng_h = np.random.default_rng([seed, 2])
    ze = IDEAL if z_errors is None else z_errors
    if ze.tip_radius_m:           # the surface the z loop follows: the specimen seen by the tip
        z = tip_dilate(z, (dy, dx), ze.tip_radius_m)
    zs = ZErrorStreams(ze, Ts, seed)
    per_line = bool(line_errors) and ze.per_path
    acc = np.zeros((h, w))
    cnt = np.zeros((h, w))
    x_end = (w - 1) * dx
    centre = np.array([(w - 1) * dx / 2.0, (h - 1) * dy / 2.0])   # scan centred on the stage's rest position
    dec = int(decimate) if decimate else max(1, h * n_line // 200_000)
    traj = {k: [] for k in ("t_s", "setpoint_m", "position_m", "u_V", "du_V", "dhat_V", "active")}
    err2, n_err = 0.0, 0
    # Lines run in groups: one kernel call and one vectorised sampling and binning per group
    # instead of per line (512 Python round trips cost more than the closed loop itself).
    # A group stays within the disturbance stream's chunk, so the stream draws the same
    # numbers as line by line and the raster is the same, bit for bit.
    per_group = max(1, stream.chunk // n_line)
    n_re = n_line - n_tr
    trace_x = np.linspace(0.0, x_end, n_tr)
    retrace_x = np.linspace(x_end, 0.0, n_re)
    steps = np.arange(n_re)
    bar = None
    if progress:
        bar = scan_bar(h, "raster", "line")

    def setpoints(rows):
        """The setpoints of the line periods of ``rows`` (trace along the row, retrace to the next)."""
        y0 = rows * dy
        y1 = np.minimum(rows + 1, h - 1) * dy
        # np.linspace(y0, y1, n_re) for every line of the group at once, with linspace's arithmetic
        retrace_y = steps[None, :] * ((y1 - y0) / max(1, n_re - 1))[:, None] + y0[:, None]
        if n_re > 1:
            retrace_y[:, -1] = y1
        r = np.empty((len(rows), n_line, 2))
        r[:, :n_tr, 0] = trace_x
        r[:, :n_tr, 1] = y0[:, None]
        r[:, n_tr:, 0] = retrace_x
        r[:, n_tr:, 1] = retrace_y
        return r.reshape(-1, 2)

    n_more = -(-n_next // n_line)          # lines after a group that the feed reads
    for g0 in range(0, h, per_group):
        if cancel is not None and cancel.is_set():
            if bar is not None:
                bar.close()
            return None
        rows = np.arange(g0, min(h, g0 + per_group))
        n_g = len(rows)
        n = n_g * n_line
        if feed.active:                    # the next lines' first setpoints (the end held after the last line)
            r_ext = setpoints(np.arange(g0, min(h, g0 + n_g + n_more)))
            if len(r_ext) < n + n_next:
                r_ext = np.vstack([r_ext, np.tile(r_ext[-1], (n + n_next - len(r_ext), 1))])
            r = r_ext[:n]
            fed = feed_window(r_ext, 0, n, look, lead)
            r_fed, ahead = fed[:n], fed[n:]
        else:
            r = setpoints(rows)
            r_fed, ahead = r, None
        drift, noise = stream.peek(n)
        logs = run_arrays(arrays, state, (r_fed - centre) / m_per_V, drift, noise, sensor_gain=stream.peek_gain(n),
                          preview=feed.preview, r_ahead_V=None if ahead is None or not feed.preview
                          else (ahead - centre) / m_per_V)
        stream.advance(n)
        on_trace = (np.arange(n) % n_line) < n_tr
        yt = logs["y_true"][on_trace] * m_per_V + centre
        ym = logs["y"][on_trace] * m_per_V + centre
        if per_line:
            draws = [zs.path() for _ in range(n_g)]
            yt = yt + np.repeat(np.array([j for _, j in draws]), n_tr, axis=0)
        if ze.lateral_drift:       # the frame's lateral drift, which the sensor does not see
            yt = yt + zs.xy_drift(((g0 * n_line + np.arange(n)) * Ts)[on_trace])
        hgt = ndimage.map_coordinates(z, [yt[:, 1] / dy, yt[:, 0] / dx], order=1, mode="nearest")
        hgt = np.concatenate([z_follow(line, Ts, z_bandwidth_Hz, descent_max_m_per_s=z_descent_max_m_per_s) for line in hgt.reshape(n_g, n_tr)])
        hgt += rng_h.standard_normal(n_g * n_tr) * height_noise_m_rms
        k_abs = g0 * n_line
        t = (k_abs + np.arange(n)) * Ts
        if ze.coloured_noise:
            hgt += zs.noise(n)[on_trace]
        if ze.z_drift_m_per_s or ze.z_drift_random_walk_m_per_sqrt_s:
            hgt += zs.drift(t[on_trace])
        if per_line:               # each trace's own tilt and engage transient, along the row
            hgt += np.concatenate([zs.path_profile(trace_x, sl) for sl, _ in draws])
        ri = np.clip(np.rint(ym[:, 1] / dy).astype(int), 0, h - 1)
        ci = np.clip(np.rint(ym[:, 0] / dx).astype(int), 0, w - 1)
        np.add.at(acc, (ri, ci), hgt)
        np.add.at(cnt, (ri, ci), 1.0)
        for e in (trace_x[None, :] - ym[:, 0].reshape(n_g, n_tr)):   # line by line, as the sum always was
            err2 += float(e @ e)
        n_err += n_g * n_tr
        sel = slice((-k_abs) % dec, None, dec)
        traj["t_s"].append(t[sel])
        traj["setpoint_m"].append(r[sel])
        traj["position_m"].append(logs["y"][sel] * m_per_V + centre)
        for key, src in (("u_V", "u"), ("du_V", "du"), ("dhat_V", "dhat"), ("active", "active")):
            traj[key].append(logs[src][sel])
        if bar is not None:
            bar.update(n_g)
    if bar is not None:
        bar.close()
    with np.errstate(invalid="ignore", divide="ignore"):
        img = np.where(cnt > 0, acc / np.maximum(cnt, 1), 0.0)
    unfilled = float(np.mean(cnt == 0))
    img = _fill_rows(img, cnt)
    trajectory = {k: np.concatenate(v) for k, v in traj.items()}
    trajectory["state"] = np.full(len(trajectory["t_s"]), SCAN_STATE, np.int8)
    return RasterResult(img, h / line_rate_Hz, float(line_rate_Hz), unfilled,
                        float(np.sqrt(err2 / max(1, n_err))), trajectory, feed.summary(controller))
