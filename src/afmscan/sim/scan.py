"""The simulated sub-sampled scan: every target visited by the closed-loop stage.

Per target, as on the real instrument (Braker & Pao's μ-path hardware):

``move``     the MPC moves the stage to the target's start; the move ends once the
             measured error has stayed within ``settle_bound_m`` (default 20 nm) on both
             axes for ``settle_hold_samples`` (default 20) samples, or is given up after
             ``move_timeout_s`` (the target is then *lost* and not measured); then the
             stage holds there for ``move_overhead_s`` (default 0: the instrument's state
             machine and its host take that long to start the engage; 3.1 ms on the seed
             authors' instrument, :mod:`afmscan.sim.instrument`);
``engage``   the tip comes down: ``lift_height_m / approach_speed_m_per_s + z_settle_s``;
``prescan``  a dwell of ``prescan_samples`` (default 150) before recording;
``scan``     a μ-path or line is a ramp of the setpoint along the row at the speed of a
             raster at ``line_rate_Hz`` (trace and retrace in one period: ``2 W f``), fed
             as it comes by default, or with the preview and lead of
             :mod:`afmscan.sim.reference_feed` (the ramp is
             known from the end of the move on: the lead starts it during the pre-scan
             dwell, so that the stage is on the ramp when recording starts); a point is a
             dwell of ``point_dwell_samples`` (default 25) that is averaged;
``tipup``    the tip is lifted: ``lift_height_m / retract_speed_m_per_s``.

The stage keeps running in closed loop through every state. The settling moves and point
dwells are constant setpoints: the controller sees zero reference increments there (a move's
step is not previewed during the tip-up before it, which would move the stage while the tip
is still near the surface, and its end is decided by the settle test as it happens). Heights are taken where the
stage really is (the truth plant's noise-free output), interpolated bilinearly from the
specimen, followed by the z loop's first-order lag (``z_bandwidth_Hz``, default 1 kHz, its fall bounded by
``z_descent_max_m_per_s``, default none; see :mod:`afmscan.sim.z_feedback`), plus ``height_noise_m_rms``, plus the instrument's height
errors (:mod:`afmscan.sim.z_errors`: tip, coloured noise, z drift, and per μ-path or line a
tilt, an engage transient and an xy offset; none by default); the recorded position is what the position sensor
reads, so tracking error and sensor noise both show up in the data. A μ-path's samples are
binned into pixels by their measured position (one value per pixel, the mean of its
samples, as an AFM's pixel clock does).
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
from .specimens import tip_dilate
from .z_errors import IDEAL, ZErrorStreams
from .z_feedback import z_follow
from .progress import scan_bar
from .sim_budget import check_line_rate, check_scan_budget, scan_sample_counts, seconds_per_sample

__all__ = ["ScanTiming", "ScanResult", "TargetScan", "simulate_scan", "check_reach", "check_specimen",
           "default_decimation", "STATES"]

STATES = ("move", "engage", "prescan", "scan", "tipup")


@dataclass(frozen=True)
class ScanTiming:
    """Time model of the instrument (SI units; see the module docstring)."""

    settle_bound_m: float = 20e-9
    settle_hold_samples: int = 20
    move_timeout_s: float = 0.05
    lift_height_m: float = 50e-9
    approach_speed_m_per_s: float = 50e-6
    z_settle_s: float = 1e-3
    retract_speed_m_per_s: float = 100e-6
    prescan_samples: int = 150
    point_dwell_samples: int = 25
    line_rate_Hz: float = 1.0
    height_noise_m_rms: float = 0.1e-9
    z_bandwidth_Hz: float = 1000.0
    z_descent_max_m_per_s: float | None = None
    move_overhead_s: float = 0.0

    def __post_init__(self):
        for k in ("settle_bound_m", "move_timeout_s", "approach_speed_m_per_s", "retract_speed_m_per_s",
                  "line_rate_Hz", "z_bandwidth_Hz"):
            if not getattr(self, k) > 0:
                raise InputError(f"{k} must be positive")
        for k in ("lift_height_m", "z_settle_s", "height_noise_m_rms", "move_overhead_s"):
            if getattr(self, k) < 0:
                raise InputError(f"{k} must not be negative")
        for k in ("settle_hold_samples", "point_dwell_samples"):
            if int(getattr(self, k)) < 1:
                raise InputError(f"{k} must be at least 1")
        if self.z_descent_max_m_per_s is not None and not self.z_descent_max_m_per_s > 0:
            raise InputError("z_descent_max_m_per_s must be positive (leave it out for a linear z loop)")
        if int(self.prescan_samples) < 0:
            raise InputError("prescan_samples must not be negative")

    @property
    def engage_s(self):
        return self.lift_height_m / self.approach_speed_m_per_s + self.z_settle_s

    @property
    def tipup_s(self):
        return self.lift_height_m / self.retract_speed_m_per_s

    def scan_speed_m_per_s(self, width_m):
        """Tip speed along a μ-path: that of a raster of ``width_m`` at ``line_rate_Hz``."""
        return 2.0 * width_m * self.line_rate_Hz


@dataclass(frozen=True)
class ScanResult:
    """Outcome of :func:`simulate_scan`.

    Attributes
    ----------
    samples : dict of ndarray
        One entry per measured pixel (μ-paths) or point: ``row``, ``col`` (measured
        position, pixel units, fractional), ``true_row``, ``true_col``, ``planned_row``,
        ``planned_col``, ``height_m``, ``t_s`` (time of the measurement), ``target``.
    times_s : dict
        Seconds per state (``move``, ``engage``, ``prescan``, ``scan``, ``tipup``) and
        ``total``.
    lost_targets : ndarray of int
        Targets whose move never settled (not measured).
    move_times_s : ndarray
        Duration of each move.
    trajectory : dict of ndarray
        Decimated: ``t_s``, ``setpoint_m`` (n, 2), ``position_m`` (measured), ``u_V``,
        ``du_V``, ``dhat_V``, ``active``, ``state`` (int8 index into :data:`STATES` of the
        instrument's state at each sample).
    stats : dict
        Controller statistics (constraint active fraction, FGM iterations, samples) and
        ``tracking_error_rms_m`` / ``tracking_error_max_m``: setpoint minus measured
        position (2-D norm) over the recorded samples (scans of μ-paths and lines, point
        dwells).
    """

    samples: dict = field(repr=False)
    times_s: dict
    lost_targets: np.ndarray
    move_times_s: np.ndarray = field(repr=False)
    trajectory: dict = field(repr=False)
    stats: dict


def check_reach(model, size_m):
    """Refuse an image larger than the stage can reach about its centre (``u_max`` through the DC gain)."""
    reach = model.u_max_V * min(abs(g) for g in model.dc_gains().values()) * model.sensor_m_per_V
    if max(size_m) > 2 * reach:
        raise InputError(f"the image ({max(size_m) * 1e6:g} um) is larger than the stage's "
                         f"reachable travel ({2 * reach * 1e6:.1f} um, +-{reach * 1e6:.1f} um about its centre)")
    return reach


def _bin_pixels(rows_meas, cols_meas, rows_true, cols_true, heights, t, shape):
    """Average a μ-path's samples per pixel of their measured position."""
    h, w = shape
    # samples the sensor placed outside the grid (an overshoot past the image's edge) are not kept
    inside = (rows_meas >= -0.5) & (rows_meas < h - 0.5) & (cols_meas >= -0.5) & (cols_meas < w - 0.5)
    if not inside.all():
        rows_meas, cols_meas, rows_true, cols_true, heights, t = (
            v[inside] for v in (rows_meas, cols_meas, rows_true, cols_true, heights, t))
    ri = np.rint(rows_meas).astype(np.int64)
    ci = np.rint(cols_meas).astype(np.int64)
    key = ri * w + ci
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)

    def mean(v):
        return np.bincount(inv, weights=v, minlength=len(uniq)) / counts
    return {"row": mean(rows_meas), "col": mean(cols_meas), "true_row": mean(rows_true),
            "true_col": mean(cols_true), "height_m": mean(heights), "t_s": mean(t),
            "pixel_row": uniq // w, "pixel_col": uniq % w}


class TargetScan:
    """The scan state machine, resumable: batches of targets scanned one after another.

    The stage's closed-loop state, the disturbance stream, the clock, the samples and the
    trajectory carry over from one :meth:`scan` call to the next, so scanning a plan in
    several batches is the same simulation as scanning it in one (what the adaptive scan of
    :mod:`afmscan.sim.adaptive_scan` does round after round). :func:`simulate_scan` is one
    batch; :meth:`result` is its :class:`ScanResult`.

    Parameters
    ----------
    shape : (int, int)
        The image grid ``(rows, cols)``.
    size_m : (float, float)
        Its physical ``(width, height)``.
    specimen_z_m : ndarray (rows, cols)
        Heights in metres (checked by :func:`simulate_scan`).
    controller, truth, timing, kind, seed, disturb, feed
        As for :func:`simulate_scan`.
    decimate : int
        Keep every ``decimate``-th sample of the trajectory.
    """

    def __init__(self, shape, size_m, specimen_z_m, controller, truth, timing=None, kind="mpc", seed=0,
                 decimate=1, disturb=True, feed=None, z_errors=None):
        self.tm = tm = timing or ScanTiming()
        self.ze = ze = IDEAL if z_errors is None else z_errors
        self.feed = feed = ReferenceFeed() if feed is None else feed
        if not isinstance(feed, ReferenceFeed):
            raise InputError("feed must be a ReferenceFeed")
        self.lead = feed.lead_samples(controller)
        self.look = int(controller.config.horizon) if feed.preview else 0
        self.shape = tuple(int(v) for v in shape)
        self.size_m = tuple(float(v) for v in size_m)
        self.z = np.asarray(specimen_z_m, float)
        self.controller = controller
        self.kind = kind
        model = controller.model
        self.Ts = model.Ts_s
        self.m_per_V = model.sensor_m_per_V
        h, w = self.shape
        self.dy, self.dx = self.size_m[1] / h, self.size_m[0] / w
        if ze.tip_radius_m:                 # the surface the z loop follows: the specimen seen by the tip
            self.z = tip_dilate(self.z, (self.dy, self.dx), ze.tip_radius_m)
        self.zs = ZErrorStreams(ze, self.Ts, seed)
        # the scan is centred on the stage's rest position, as an AFM centres its scan field
        self.centre = np.array([(w - 1) * self.dx / 2.0, (h - 1) * self.dy / 2.0])
        self.arrays = pack_loop(controller, truth, kind)
        self.state = initial_state(self.arrays)
        self.stream = DisturbanceStream(truth, seed, disturb)
        self.rng_h = np.random.default_rng([seed, 1])
        self.bound_V = np.full(2, tm.settle_bound_m / self.m_per_V)
        self.n_timeout = max(1, int(round(tm.move_timeout_s / self.Ts)))
        self.n_overhead = int(round(tm.move_overhead_s / self.Ts))
        self.n_engage = int(round(tm.engage_s / self.Ts))
        self.n_tipup = int(round(tm.tipup_s / self.Ts))
        self.n_pre = int(tm.prescan_samples)
        self.speed = tm.scan_speed_m_per_s(self.size_m[0])
        self.dec = max(1, int(decimate))
        self.counts = dict.fromkeys(STATES, 0)
        self.samples = {k: [] for k in ("row", "col", "true_row", "true_col", "planned_row", "planned_col",
                                        "height_m", "t_s", "target")}
        self.lost, self.move_times = [], []
        self.traj = {k: [] for k in ("t_s", "setpoint_m", "position_m", "u_V", "du_V", "dhat_V", "active", "state")}
        self.code = {s: np.int8(i) for i, s in enumerate(STATES)}
        self.totals = {"active": 0, "iters": 0, "samples": 0}
        self.err = {"sum2": 0.0, "max": 0.0, "n": 0}
        self.k_abs = 0
        self.n_targets = 0
        self.position_m = self.centre.copy()

    @property
    def t_s(self):
        """Simulated time so far, seconds."""
        return self.k_abs * self.Ts

    def _run(self, r_m, phase, stop=False, ahead_m=None, setpoint_m=None):
        """Run the loop on the fed setpoints ``r_m`` (and, with preview, the next ``ahead_m``:
        default ``r_m``'s last held); ``phase`` is a STATES name or one int8 code per sample;
        ``setpoint_m`` is what the trajectory logs as the setpoint (default ``r_m``)."""
        tm, traj, dec, centre, m_per_V = self.tm, self.traj, self.dec, self.centre, self.m_per_V
        preview = self.feed.preview
        k_abs = self.k_abs
        n = len(r_m)
        st = np.broadcast_to(self.code[phase] if isinstance(phase, str) else np.asarray(phase, np.int8), (n,))
        drift, noise = self.stream.peek(n)
        ahead = None if not preview or ahead_m is None else (ahead_m - centre) / m_per_V
        logs = run_arrays(self.arrays, self.state, (r_m - centre) / m_per_V, drift, noise,
                          stop_bound_V=self.bound_V if stop else None,
                          stop_hold=tm.settle_hold_samples if stop else 0, sensor_gain=self.stream.peek_gain(n),
                          preview=preview, r_ahead_V=ahead)
        nd = logs["n_done"]
        self.stream.advance(nd)
        t = (k_abs + np.arange(nd)) * self.Ts
        sel = slice((-k_abs) % dec, None, dec)
        traj["t_s"].append(t[sel])
        traj["setpoint_m"].append((r_m if setpoint_m is None else setpoint_m)[:nd][sel])
        traj["position_m"].append(logs["y"][sel] * m_per_V + centre)
        for key, src in (("u_V", "u"), ("du_V", "du"), ("dhat_V", "dhat"), ("active", "active")):
            traj[key].append(logs[src][sel])
        traj["state"].append(st[:nd][sel])
        self.totals["active"] += int(logs["active"].any(axis=1).sum())
        self.totals["iters"] += int(logs["iters"].sum())
        self.totals["samples"] += nd
        self.k_abs += nd
        return logs, t

    def _heights(self, y_true_V, t_s, offset_m=None):
        """Recorded heights where the stage truly is (plus a path's xy offset), and that position in pixels."""
        rows = (y_true_V[:, 1] * self.m_per_V + self.centre[1]) / self.dy
        cols = (y_true_V[:, 0] * self.m_per_V + self.centre[0]) / self.dx
        if offset_m is not None:            # the tip is off where the sensor says by the path's jitter
            rows = rows + offset_m[1] / self.dy
            cols = cols + offset_m[0] / self.dx
        if self.ze.lateral_drift:           # and by the frame's lateral drift, which the sensor does not see
            d = self.zs.xy_drift(t_s)
            rows = rows + d[:, 1] / self.dy
            cols = cols + d[:, 0] / self.dx
        hgt = ndimage.map_coordinates(self.z, [rows, cols], order=1, mode="nearest")
        hgt = z_follow(hgt, self.Ts, self.tm.z_bandwidth_Hz, descent_max_m_per_s=self.tm.z_descent_max_m_per_s)
        hgt = hgt + self.rng_h.standard_normal(len(hgt)) * self.tm.height_noise_m_rms
        ze = self.ze
        if ze.coloured_noise:
            hgt = hgt + self.zs.noise(len(hgt))
        if ze.z_drift_m_per_s or ze.z_drift_random_walk_m_per_sqrt_s:
            hgt = hgt + self.zs.drift(t_s)
        return hgt, rows, cols

    def _track(self, r_m, y_m):
        """Tracking error (setpoint minus measured position, both axes) of recorded samples."""
        err = self.err
        e = np.hypot(*(r_m[:len(y_m)] - y_m).T)
        err["sum2"] += float(e @ e)
        err["max"] = max(err["max"], float(e.max()) if len(e) else 0.0)
        err["n"] += len(e)

    def scan(self, segments, bar=None):
        """Visit ``segments`` ``(row, col_start, length_px)`` in the given order from where the stage is.

        Targets are numbered on from the previous calls. Returns the range of their numbers.
        """
        segs = np.asarray(segments, np.int64).reshape(-1, 3)
        first = self.n_targets
        starts = np.column_stack([segs[:, 1] * self.dx, segs[:, 0] * self.dy]).astype(float)
        ends = np.column_stack([(segs[:, 1] + segs[:, 2] - 1) * self.dx, segs[:, 0] * self.dy]).astype(float)
        for j in range(len(segs)):
            self._target(first + j, segs[j], starts[j], ends[j])
            if bar is not None:
                bar.update(1)
        self.n_targets = first + len(segs)
        return range(first, self.n_targets)

    def _target(self, i, seg, start, end):
        tm, counts, code, samples = self.tm, self.counts, self.code, self.samples
        m_per_V, centre, dy, dx, Ts = self.m_per_V, self.centre, self.dy, self.dx, self.Ts
        n_engage, n_pre, n_tipup = self.n_engage, self.n_pre, self.n_tipup
        look, lead = self.look, self.lead
        row, c0, length = (int(v) for v in seg)
        is_point = length == 1
        n_hold = n_engage + n_pre + (tm.point_dwell_samples if is_point else 0)
        if is_point:                   # a constant setpoint from the move to the tip-up
            hold = np.tile(start, (n_hold + look, 1))
        else:                          # the ramp, on its own clock: k < 0 is the hold before it
            n_scan = max(2, int(np.ceil((end[0] - start[0]) / self.speed / Ts)) + 1)
            ramp = np.column_stack([np.linspace(start[0], end[0], n_scan), np.full(n_scan, start[1])])
            hold = feed_window(ramp, -n_hold, 0, look, lead)
        logs, _ = self._run(np.tile(start, (self.n_timeout, 1)), "move", stop=True, ahead_m=hold[:look])
        nd = logs["n_done"]
        counts["move"] += nd
        self.move_times.append(nd * Ts)
        settled = nd < self.n_timeout or bool(np.all(np.abs(logs["y"][-tm.settle_hold_samples:] * m_per_V + centre
                                                            - start) <= tm.settle_bound_m))
        if self.n_overhead:            # the state machine's own time before the engage, the stage held
            self._run(np.tile(start, (self.n_overhead, 1)), "move", ahead_m=hold[:look])
            counts["move"] += self.n_overhead
            self.move_times[-1] += self.n_overhead * Ts
        counts["engage"] += n_engage
        counts["prescan"] += n_pre
        hold_states = np.repeat([code["engage"], code["prescan"], code["scan"]],
                                [n_engage, n_pre, n_hold - n_engage - n_pre])
        logs, t = self._run(hold[:n_hold], hold_states, ahead_m=hold[n_hold:],
                            setpoint_m=np.tile(start, (n_hold, 1)))
        if is_point:
            counts["scan"] += tm.point_dwell_samples
            meas = slice(n_hold - tm.point_dwell_samples, n_hold)
            if settled:
                hgt, rr, cc = self._heights(logs["y_true"][meas], t[meas])
                ym = logs["y"][meas] * m_per_V + centre
                self._track(np.tile(start, (len(ym), 1)), ym)
                for key, val in (("row", ym[:, 1].mean() / dy), ("col", ym[:, 0].mean() / dx),
                                 ("true_row", rr.mean()), ("true_col", cc.mean()),
                                 ("planned_row", float(row)), ("planned_col", float(c0)),
                                 ("height_m", hgt.mean()), ("t_s", t[meas].mean()), ("target", i)):
                    samples[key].append(np.atleast_1d(val))
        else:
            fed = feed_window(ramp, 0, n_scan, look, lead)
            logs, t = self._run(fed[:n_scan], "scan", ahead_m=fed[n_scan:], setpoint_m=ramp)
            counts["scan"] += n_scan
            if settled:
                slope, jitter = self.zs.path() if self.ze.per_path else (0.0, None)
                hgt, rr, cc = self._heights(logs["y_true"], t, jitter)
                if self.ze.per_path:       # the path's own tilt and engage transient, along its length
                    hgt = hgt + self.zs.path_profile(np.abs(ramp[:len(hgt), 0] - ramp[0, 0]), slope)
                ym = logs["y"] * m_per_V + centre
                self._track(ramp, ym)
                b = _bin_pixels(ym[:, 1] / dy, ym[:, 0] / dx, rr, cc, hgt, t, self.shape)
                n_px = len(b["row"])
                for key in ("row", "col", "true_row", "true_col", "height_m", "t_s"):
                    samples[key].append(b[key])
                samples["planned_row"].append(np.full(n_px, float(row)))
                samples["planned_col"].append(b["pixel_col"].astype(float))
                samples["target"].append(np.full(n_px, i))
            start = end
        self._run(np.tile(start, (n_tipup, 1)), "tipup")
        counts["tipup"] += n_tipup
        self.position_m = np.asarray(start, float).copy()
        if not settled:
            self.lost.append(i)

    def samples_so_far(self):
        """The samples measured so far (concatenated copies), as in :attr:`ScanResult.samples`."""
        out = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in self.samples.items()}
        out["target"] = out["target"].astype(np.int64)
        return out

    def result(self):
        """The :class:`ScanResult` of everything scanned so far."""
        Ts, move_times, model = self.Ts, self.move_times, self.controller.model
        out = self.samples_so_far()
        times = {k: self.counts[k] * Ts for k in STATES}
        times["total"] = sum(times.values())
        trajectory = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in self.traj.items()}
        trajectory["state"] = trajectory["state"].astype(np.int8)
        totals, err = self.totals, self.err
        stats = {
            "controller": self.kind,
            "samples": totals["samples"],
            "constraint_active_fraction": totals["active"] / max(1, totals["samples"]),
            "fgm_iterations_mean": totals["iters"] / max(1, totals["samples"] * model.n_inputs),
            "kappa": float(self.controller.kappa),
            "n_lost": len(self.lost),
            "move_time_median_s": float(np.median(move_times)) if move_times else 0.0,
            "move_time_max_s": float(np.max(move_times)) if move_times else 0.0,
            "trajectory_decimation": self.dec,
            "tracking_error_rms_m": float(np.sqrt(err["sum2"] / err["n"])) if err["n"] else 0.0,
            "tracking_error_max_m": err["max"],
            "feed": self.feed.summary(self.controller),
        }
        return ScanResult(out, times, np.array(self.lost, np.int64), np.array(move_times), trajectory, stats)


def check_specimen(specimen_z_m, shape):
    """The specimen as float64, refused if its grid is not ``shape`` or it has NaN/inf heights."""
    z = np.asarray(specimen_z_m, float)
    if z.shape != tuple(shape):
        raise InputError(f"specimen grid {z.shape} does not match the plan's {tuple(shape)}")
    if not np.all(np.isfinite(z)):
        raise InputError("the specimen has NaN or infinite heights")
    return z


def default_decimation(n_samples_estimate):
    """Trajectory decimation keeping about 200 000 samples of a scan of ``n_samples_estimate``."""
    return max(1, int(n_samples_estimate) // 200_000)


def simulate_scan(plan, specimen_z_m, controller, truth, timing=None, kind="mpc", seed=0,
                  decimate=None, progress=False, disturb=True, feed=None, z_errors=None):
    """Simulate the sub-sampled scan of ``plan`` over a specimen on the closed-loop stage.

    Parameters
    ----------
    plan : ScanPlan
        From :func:`afmscan.plan.planner.plan_scan`; its grid must match the specimen.
    specimen_z_m : ndarray (rows, cols)
        Height map in metres on the plan's pixel grid.
    controller : StageController
    truth : TruthPlant
    timing : ScanTiming, optional
    kind : {"mpc", "linear"}
    seed : int
        Seed of drift, sensor noise and height noise.
    decimate : int, optional
        Keep every ``decimate``-th sample of the trajectory (default: about 200 000 kept).
    progress : bool
        Show a progress bar on stderr.
    feed : ReferenceFeed, optional
        Preview and lead of the ramps (default ``ReferenceFeed()``: neither).
    z_errors : ZErrors, optional
        The instrument's height errors (:mod:`afmscan.sim.z_errors`; default none).

    Returns
    -------
    ScanResult
        ``stats["feed"]`` says how the ramps were fed; the trajectory's ``setpoint_m`` is the
        ramp itself, not the early reference the controller was fed.
    """
    tm = timing or ScanTiming()
    z = check_specimen(specimen_z_m, plan.shape)
    model = controller.model
    Ts = model.Ts_s
    dx = plan.pixel_size_m[1]
    check_reach(model, plan.size_m)

    check_line_rate(tm.line_rate_Hz, plan.shape[1], Ts)
    n_all, n_long = scan_sample_counts(plan, tm, Ts)
    check_scan_budget(n_all, n_long, f"a {plan.pattern} scan of {plan.n_targets} targets at --line-rate "
                                     f"{tm.line_rate_Hz:g} Hz ({n_all * Ts:.3g} s simulated)",
                      seconds_per_sample(controller.config if kind == "mpc" else None))
    n_engage = int(round(tm.engage_s / Ts))
    n_tipup = int(round(tm.tipup_s / Ts))
    speed = tm.scan_speed_m_per_s(plan.size_m[0])
    n_est = max(1, plan.n_targets) * (300 + n_engage + int(tm.prescan_samples) + n_tipup) + int(
        np.sum(plan.segments[:, 2] - 1) * dx / speed / Ts)
    dec = int(decimate) if decimate else default_decimation(n_est)
    scanner = TargetScan(plan.shape, plan.size_m, z, controller, truth, tm, kind, seed, dec, disturb, feed,
                         z_errors)
    bar = None
    if progress:
        bar = scan_bar(plan.n_targets, "scan", "target")
    scanner.scan(plan.segments, bar)
    if bar is not None:
        bar.close()
    return scanner.result()
