"""The simulated sub-sampled scan: every target visited by the closed-loop stage.

Per target, as on the real instrument (Braker & Pao's μ-path hardware):

``move``     the MPC moves the stage to the target's start; the move ends once the
             measured error has stayed within ``settle_bound_m`` (default 20 nm) on both
             axes for ``settle_hold_samples`` (default 20) samples, or is given up after
             ``move_timeout_s`` (the target is then *lost* and not measured);
``engage``   the tip comes down: ``lift_height_m / approach_speed_m_per_s + z_settle_s``;
``prescan``  a dwell of ``prescan_samples`` (default 150) before recording;
``scan``     a μ-path or line is a ramp of the setpoint along the row at the speed of a
             raster at ``line_rate_Hz`` (trace and retrace in one period: ``2 W f``); a
             point is a dwell of ``point_dwell_samples`` (default 25) that is averaged;
``tipup``    the tip is lifted: ``lift_height_m / retract_speed_m_per_s``.

The stage keeps running in closed loop through every state. Heights are taken where the
stage really is (the truth plant's noise-free output), interpolated bilinearly from the
specimen, followed by the z loop's first-order lag (``z_bandwidth_Hz``, default 1 kHz; see
:mod:`afmscan.sim.z_feedback`), plus ``height_noise_m_rms``; the recorded position is what the position sensor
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
from .z_feedback import z_follow

__all__ = ["ScanTiming", "ScanResult", "simulate_scan", "check_reach", "STATES"]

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

    def __post_init__(self):
        for k in ("settle_bound_m", "move_timeout_s", "approach_speed_m_per_s", "retract_speed_m_per_s",
                  "line_rate_Hz", "z_bandwidth_Hz"):
            if not getattr(self, k) > 0:
                raise InputError(f"{k} must be positive")
        for k in ("lift_height_m", "z_settle_s", "height_noise_m_rms"):
            if getattr(self, k) < 0:
                raise InputError(f"{k} must not be negative")
        for k in ("settle_hold_samples", "point_dwell_samples"):
            if int(getattr(self, k)) < 1:
                raise InputError(f"{k} must be at least 1")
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


def simulate_scan(plan, specimen_z_m, controller, truth, timing=None, kind="mpc", seed=0,
                  decimate=None, progress=False, disturb=True):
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

    Returns
    -------
    ScanResult
    """
    tm = timing or ScanTiming()
    z = np.asarray(specimen_z_m, float)
    if z.shape != tuple(plan.shape):
        raise InputError(f"specimen grid {z.shape} does not match the plan's {tuple(plan.shape)}")
    if not np.all(np.isfinite(z)):
        raise InputError("the specimen has NaN or infinite heights")
    model = controller.model
    Ts = model.Ts_s
    m_per_V = model.sensor_m_per_V
    dy, dx = plan.pixel_size_m
    # the scan is centred on the stage's rest position, as an AFM centres its scan field
    centre = plan.centre_m
    check_reach(model, plan.size_m)
    from .sim_budget import check_line_rate, check_scan_budget, scan_sample_counts, seconds_per_sample

    check_line_rate(tm.line_rate_Hz, plan.shape[1], Ts)
    n_all, n_long = scan_sample_counts(plan, tm, Ts)
    check_scan_budget(n_all, n_long, f"a {plan.pattern} scan of {plan.n_targets} targets at --line-rate "
                                     f"{tm.line_rate_Hz:g} Hz ({n_all * Ts:.3g} s simulated)",
                      seconds_per_sample(controller.config if kind == "mpc" else None))
    arrays = pack_loop(controller, truth, kind)
    state = initial_state(arrays)
    stream = DisturbanceStream(truth, seed, disturb)
    rng_h = np.random.default_rng([seed, 1])
    bound_V = np.full(2, tm.settle_bound_m / m_per_V)
    n_timeout = max(1, int(round(tm.move_timeout_s / Ts)))
    n_engage = int(round(tm.engage_s / Ts))
    n_tipup = int(round(tm.tipup_s / Ts))
    n_pre = int(tm.prescan_samples)
    speed = tm.scan_speed_m_per_s(plan.size_m[0])
    counts = dict.fromkeys(STATES, 0)
    samples = {k: [] for k in ("row", "col", "true_row", "true_col", "planned_row", "planned_col",
                               "height_m", "t_s", "target")}
    lost, move_times = [], []
    starts, ends = plan.starts_m, plan.ends_m
    n_est = max(1, plan.n_targets) * (300 + n_engage + n_pre + n_tipup) + int(
        np.sum(plan.segments[:, 2] - 1) * dx / speed / Ts)
    dec = int(decimate) if decimate else max(1, n_est // 200_000)
    traj = {k: [] for k in ("t_s", "setpoint_m", "position_m", "u_V", "du_V", "dhat_V", "active", "state")}
    code = {s: np.int8(i) for i, s in enumerate(STATES)}
    totals = {"active": 0, "iters": 0, "samples": 0}
    k_abs = 0

    def run(r_m, phase, stop=False):
        """Run the loop on ``r_m``; ``phase`` is a STATES name or one int8 code per sample."""
        nonlocal k_abs
        n = len(r_m)
        st = np.broadcast_to(code[phase] if isinstance(phase, str) else np.asarray(phase, np.int8), (n,))
        drift, noise = stream.peek(n)
        logs = run_arrays(arrays, state, (r_m - centre) / m_per_V, drift, noise,
                          stop_bound_V=bound_V if stop else None,
                          stop_hold=tm.settle_hold_samples if stop else 0, sensor_gain=stream.peek_gain(n))
        nd = logs["n_done"]
        stream.advance(nd)
        t = (k_abs + np.arange(nd)) * Ts
        sel = slice((-k_abs) % dec, None, dec)
        traj["t_s"].append(t[sel])
        traj["setpoint_m"].append(r_m[:nd][sel])
        traj["position_m"].append(logs["y"][sel] * m_per_V + centre)
        for key, src in (("u_V", "u"), ("du_V", "du"), ("dhat_V", "dhat"), ("active", "active")):
            traj[key].append(logs[src][sel])
        traj["state"].append(st[:nd][sel])
        totals["active"] += int(logs["active"].any(axis=1).sum())
        totals["iters"] += int(logs["iters"].sum())
        totals["samples"] += nd
        k_abs += nd
        return logs, t

    def heights(y_true_V):
        rows = (y_true_V[:, 1] * m_per_V + centre[1]) / dy
        cols = (y_true_V[:, 0] * m_per_V + centre[0]) / dx
        hgt = ndimage.map_coordinates(z, [rows, cols], order=1, mode="nearest")
        hgt = z_follow(hgt, Ts, tm.z_bandwidth_Hz)
        return hgt + rng_h.standard_normal(len(hgt)) * tm.height_noise_m_rms, rows, cols

    err = {"sum2": 0.0, "max": 0.0, "n": 0}

    def track(r_m, y_m):
        """Tracking error (setpoint minus measured position, both axes) of recorded samples."""
        e = np.hypot(*(r_m[:len(y_m)] - y_m).T)
        err["sum2"] += float(e @ e)
        err["max"] = max(err["max"], float(e.max()) if len(e) else 0.0)
        err["n"] += len(e)

    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=plan.n_targets, desc="scan", unit="target", leave=False, file=None)
    for i in range(plan.n_targets):
        row, c0, length = (int(v) for v in plan.segments[i])
        start, end = starts[i], ends[i]
        logs, _ = run(np.tile(start, (n_timeout, 1)), "move", stop=True)
        nd = logs["n_done"]
        counts["move"] += nd
        move_times.append(nd * Ts)
        settled = nd < n_timeout or bool(np.all(np.abs(logs["y"][-tm.settle_hold_samples:] * m_per_V + centre - start)
                                               <= tm.settle_bound_m))
        counts["engage"] += n_engage
        counts["prescan"] += n_pre
        is_point = length == 1
        n_hold = n_engage + n_pre + (tm.point_dwell_samples if is_point else 0)
        hold_states = np.repeat([code["engage"], code["prescan"], code["scan"]],
                                [n_engage, n_pre, n_hold - n_engage - n_pre])
        logs, t = run(np.tile(start, (n_hold, 1)), hold_states)
        if is_point:
            counts["scan"] += tm.point_dwell_samples
            meas = slice(n_hold - tm.point_dwell_samples, n_hold)
            if settled:
                hgt, rr, cc = heights(logs["y_true"][meas])
                ym = logs["y"][meas] * m_per_V + centre
                track(np.tile(start, (len(ym), 1)), ym)
                for key, val in (("row", ym[:, 1].mean() / dy), ("col", ym[:, 0].mean() / dx),
                                 ("true_row", rr.mean()), ("true_col", cc.mean()),
                                 ("planned_row", float(row)), ("planned_col", float(c0)),
                                 ("height_m", hgt.mean()), ("t_s", t[meas].mean()), ("target", i)):
                    samples[key].append(np.atleast_1d(val))
        else:
            n_scan = max(2, int(np.ceil((end[0] - start[0]) / speed / Ts)) + 1)
            ramp = np.column_stack([np.linspace(start[0], end[0], n_scan), np.full(n_scan, start[1])])
            logs, t = run(ramp, "scan")
            counts["scan"] += n_scan
            if settled:
                hgt, rr, cc = heights(logs["y_true"])
                ym = logs["y"] * m_per_V + centre
                track(ramp, ym)
                b = _bin_pixels(ym[:, 1] / dy, ym[:, 0] / dx, rr, cc, hgt, t, plan.shape)
                n_px = len(b["row"])
                for key in ("row", "col", "true_row", "true_col", "height_m", "t_s"):
                    samples[key].append(b[key])
                samples["planned_row"].append(np.full(n_px, float(row)))
                samples["planned_col"].append(b["pixel_col"].astype(float))
                samples["target"].append(np.full(n_px, i))
            start = end
        logs, _ = run(np.tile(start, (n_tipup, 1)), "tipup")
        counts["tipup"] += n_tipup
        if not settled:
            lost.append(i)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    out = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in samples.items()}
    out["target"] = out["target"].astype(np.int64)
    times = {k: counts[k] * Ts for k in STATES}
    times["total"] = sum(times.values())
    trajectory = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in traj.items()}
    trajectory["state"] = trajectory["state"].astype(np.int8)
    stats = {
        "controller": kind,
        "samples": totals["samples"],
        "constraint_active_fraction": totals["active"] / max(1, totals["samples"]),
        "fgm_iterations_mean": totals["iters"] / max(1, totals["samples"] * model.n_inputs),
        "kappa": float(controller.kappa),
        "n_lost": len(lost),
        "move_time_median_s": float(np.median(move_times)) if move_times else 0.0,
        "move_time_max_s": float(np.max(move_times)) if move_times else 0.0,
        "trajectory_decimation": dec,
        "tracking_error_rms_m": float(np.sqrt(err["sum2"] / err["n"])) if err["n"] else 0.0,
        "tracking_error_max_m": err["max"],
    }
    return ScanResult(out, times, np.array(lost, np.int64), np.array(move_times), trajectory, stats)
