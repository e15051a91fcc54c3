"""The simulated scan of a continuous path: the stage tracks a moving reference, tip engaged.

A continuous path (:class:`afmscan.plan.paths.PathPlan`) is scanned in one go, with the
time accounting of :mod:`afmscan.sim.scan`:

``move``     from the rest position (the image centre) to the path's start, with the
             settle test of a target move (20 nm held 20 samples, or the timeout);
``engage``   the tip comes down once: ``lift_height_m / approach_speed_m_per_s + z_settle_s``;
``prescan``  a dwell of ``prescan_samples`` at the start;
``scan``     the reference is the path, one setpoint per sample, fed to the closed loop
             as it comes by default, or with the preview and lead of
             :mod:`afmscan.sim.reference_feed` (the next ``N`` setpoints enter the QP, and
             the path is fed early by the nominal closed loop's lag, so the stage is where
             the path is at each sample; the lead starts moving the stage during the
             pre-scan dwell);
``tipup``    the tip is lifted once at the end.

Heights are taken where the stage really is (the truth plant's noise-free output),
interpolated bilinearly from the specimen, followed by the z loop's first-order lag over
the whole trace (:func:`afmscan.sim.z_feedback.z_follow`, carried from block to block),
plus ``height_noise_m_rms``. The samples are binned into the pixel of their *measured*
position, one value per pixel (the mean of its samples) at the mean measured position,
so samples off the grid reach the reconstructor with fractional positions; the pixels come in
the order the path first reached them (acquisition order, which the reconstruction's hold-out
reads: :func:`afmscan.recon.auto.holdout_split`). A path too
fast for the stage shows up as tracking error; one faster than the slew limit allows is
refused (:func:`check_path_speed`).

Velocity limit (from the model): with the increment bound ``du_max_V`` per sample, the
input can ramp at most ``du_max_V / Ts``, and at frequencies below the first resonance the
stage follows the input through its DC gain ``g`` (sensor V per control V), so an axis
moves at most ``du_max_V * |g| * sensor_m_per_V / Ts`` (17.5 mm/s on x, 16.8 mm/s on y for the
NPXY100A). Paths faster than the closed-loop bandwidth track badly well before that; that
is measured (tracking error), not refused.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .._shared.errors import InputError
from ..stage.disturbance_stream import DisturbanceStream
from .closed_loop import run_arrays
from .packing import initial_state, pack_loop
from .reference_feed import ReferenceFeed, feed_window
from .scan import STATES, ScanResult, ScanTiming, check_reach
from .specimens import tip_dilate
from .z_errors import IDEAL, ZErrorStreams
from .z_feedback import z_follow
from .progress import scan_bar

__all__ = ["simulate_path", "stage_speed_limits", "check_path_speed", "check_nominal_speed", "reference_window",
           "BLOCK_SAMPLES"]

#: Samples per call of the closed-loop kernel during the scan (progress and memory granularity).
BLOCK_SAMPLES = 1 << 16


def stage_speed_limits(model, truth=None):
    """Largest steady speed of each axis, m/s: the slew limit through the DC gain.

    ``v_max = du_max_V * |g_dc| * sensor_m_per_V / Ts_s`` per axis, with ``du_max_V`` the
    smaller of the model's and the truth plant's amplifier bound.

    Returns
    -------
    dict
        ``{axis name: v_max}`` and, under ``"detail"``, the figures it comes from.
    """
    du = float(model.du_max_V)
    if truth is not None:
        du = min(du, float(truth.config.du_max_V))
    g = model.dc_gains()
    out = {name: du * abs(g[name]) * model.sensor_m_per_V / model.Ts_s for name in model.axis_names}
    out["detail"] = {"du_max_V": du, "dc_gain": {k: abs(v) for k, v in g.items()},
                     "sensor_m_per_V": model.sensor_m_per_V, "Ts_s": model.Ts_s}
    return out


def check_path_speed(plan, model, truth=None, option="--line-rate"):
    """Refuse a path whose reference moves faster than an axis can follow.

    Raises
    ------
    InputError
        One line naming the axis, the speed the path needs, the limit and where it comes
        from, and the largest line rate (or the shortest frame time) that fits.
    """
    lim = stage_speed_limits(model, truth)
    d = lim["detail"]
    need = plan.peak_axis_speed_m_per_s
    worst, ratio = None, 0.0
    for k, name in enumerate(model.axis_names):
        r = need[k] / lim[name]
        if r > ratio:
            worst, ratio = k, r
    if ratio <= 1.0:
        return lim
    name = model.axis_names[worst]
    rate = plan.speed_m_per_s / (2.0 * plan.size_m[0])
    fix = (f"use --line-rate at most {rate / ratio:.4g} Hz" if option == "--line-rate"
           else f"use --frame-time at least {plan.duration_s * ratio:.4g} s")
    raise InputError(
        f"the {plan.pattern} path needs {need[worst] * 1e3:.3g} mm/s on {name} but the stage follows at most "
        f"{lim[name] * 1e3:.3g} mm/s (slew limit {d['du_max_V']:g} V/sample x DC gain {d['dc_gain'][name]:.3g} x "
        f"{d['sensor_m_per_V'] * 1e6:g} um/V per {d['Ts_s'] * 1e6:g} us sample); {fix}")


def check_nominal_speed(speed_m_per_s, line_rate_Hz, model, truth=None, pattern="path"):
    """Refuse, before planning, a tip speed no path could reach: above both axes' limits together.

    A path's tip speed is at most ``hypot(v_max_x, v_max_y)``; anything faster fails
    :func:`check_path_speed` whatever the path, so say so before the plan is made.
    """
    lim = stage_speed_limits(model, truth)
    top = float(np.hypot(*[lim[n] for n in model.axis_names]))
    if speed_m_per_s > top:
        ratio = speed_m_per_s / top
        raise InputError(f"a {pattern} at {speed_m_per_s * 1e3:.3g} mm/s is faster than the stage can move "
                         f"({top * 1e3:.3g} mm/s on both axes together: slew limit {lim['detail']['du_max_V']:g} "
                         f"V/sample through the DC gains); use --line-rate at most {line_rate_Hz / ratio:.4g} Hz")
    return top


def reference_window(reference_m, k0, k1, lookahead=0, lead=None):
    """The setpoints fed for samples ``k0 .. k1 - 1`` (and ``lookahead`` more).

    The one place the path scan cuts its reference into kernel blocks
    (:func:`afmscan.sim.reference_feed.feed_window`): with ``lookahead = N`` the rows after
    the block are the preview's next setpoints, with ``lead`` (samples per axis) the path is
    fed early; the first point is held before the start and the last after the end.
    """
    return feed_window(reference_m, k0, k1, lookahead, lead)


def simulate_path(plan, specimen_z_m, controller, truth, timing=None, kind="mpc", seed=0, decimate=None,
                  progress=False, disturb=True, block_samples=BLOCK_SAMPLES, check_speed=True, feed=None,
                  z_errors=None):
    """Simulate the scan of a continuous path over a specimen on the closed-loop stage.

    Parameters
    ----------
    plan : PathPlan
        From :func:`afmscan.plan.paths.plan_path`; its grid must match the specimen and its
        sample period the stage's.
    specimen_z_m : ndarray (rows, cols)
        Height map in metres on the plan's pixel grid.
    controller : StageController
    truth : TruthPlant
    timing : ScanTiming, optional
        Engage, prescan and tip-up times, settle test, z loop and height noise
        (``line_rate_Hz`` is not used: the plan carries its speed).
    kind : {"mpc", "linear"}
    seed : int
        Seed of drift, sensor noise and height noise.
    decimate : int, optional
        Keep every ``decimate``-th sample of the trajectory (default: about 200 000 kept).
    progress : bool
        Show a progress bar on stderr.
    check_speed : bool
        Refuse a path faster than the slew limit allows (:func:`check_path_speed`).
    feed : ReferenceFeed, optional
        Preview and lead of the reference (default ``ReferenceFeed()``: neither, the path fed as it
        comes; :mod:`afmscan.sim.reference_feed`);
        ``afmscan.sim.reference_feed.NO_FEED`` feeds the path as it comes.
    z_errors : ZErrors, optional
        The instrument's height errors (:mod:`afmscan.sim.z_errors`: tip, coloured noise and z
        drift; a continuous path is one path, so no per-path artefacts). Default none.

    Returns
    -------
    ScanResult
        As :func:`afmscan.sim.scan.simulate_scan` (the same trajectory fields, so the
        Rerun recording draws it); ``samples["target"]`` is 0 for every sample and
        ``stats`` adds ``tracking_error_rms_m`` / ``tracking_error_max_m`` (setpoint minus
        measured position, 2-D, over the scan), ``tracking_error_true_rms_m`` /
        ``_max_m`` (against where the stage really was), ``start_settled``,
        ``z_lag_px`` (the z loop's lag at the nominal speed, in pixels),
        ``samples_outside_field`` (raw samples whose measured position fell outside the
        grid: an overshooting stage measures beside the image; they are not kept),
        ``feed`` (:meth:`ReferenceFeed.summary`) and the plan's summary under ``path``.
        The trajectory's ``setpoint_m`` is the path itself (what the tracking error is
        measured against), not the early reference the controller was fed.
    """
    tm = timing or ScanTiming()
    ze = IDEAL if z_errors is None else z_errors
    z = np.asarray(specimen_z_m, float)
    if z.shape != tuple(plan.shape):
        raise InputError(f"specimen grid {z.shape} does not match the plan's {tuple(plan.shape)}")
    if not np.all(np.isfinite(z)):
        raise InputError("the specimen has NaN or infinite heights")
    model = controller.model
    Ts = model.Ts_s
    if ze.tip_radius_m:           # the surface the z loop follows: the specimen seen by the tip
        z = tip_dilate(z, plan.pixel_size_m, ze.tip_radius_m)
    zs = ZErrorStreams(ze, Ts, seed)
    if abs(plan.Ts_s - Ts) > 1e-12 * Ts:
        raise InputError(f"the path is sampled every {plan.Ts_s * 1e6:g} us but the stage runs every {Ts * 1e6:g} us")
    check_reach(model, plan.size_m)
    if check_speed:
        check_path_speed(plan, model, truth)
    m_per_V = model.sensor_m_per_V
    h, w = plan.shape
    dy, dx = plan.pixel_size_m
    centre = plan.centre_m
    ref = np.asarray(plan.positions_m, float)
    n_path = len(ref)
    feed = ReferenceFeed() if feed is None else feed
    lead = feed.lead_samples(controller)
    look = int(controller.config.horizon) if feed.preview else 0
    arrays = pack_loop(controller, truth, kind)
    state = initial_state(arrays)
    stream = DisturbanceStream(truth, seed, disturb)
    rng_h = np.random.default_rng([seed, 3])
    bound_V = np.full(2, tm.settle_bound_m / m_per_V)
    n_timeout = max(1, int(round(tm.move_timeout_s / Ts)))
    n_engage = int(round(tm.engage_s / Ts))
    n_tipup = int(round(tm.tipup_s / Ts))
    n_pre = int(tm.prescan_samples)
    dec = int(decimate) if decimate else max(1, (n_path + n_timeout + n_engage + n_pre + n_tipup) // 200_000)
    traj = {k: [] for k in ("t_s", "setpoint_m", "position_m", "u_V", "du_V", "dhat_V", "active")}
    totals = {"active": 0, "iters": 0, "samples": 0}
    k_abs = 0

    def run(r_m, stop=False, ahead_m=None, setpoint_m=None):
        """Run the loop on the fed setpoints ``r_m`` (and, with preview, the next ``ahead_m``);
        ``setpoint_m`` is what the trajectory logs as the setpoint (default ``r_m``)."""
        nonlocal k_abs
        n = len(r_m)
        drift, noise = stream.peek(n)
        ahead = None if not feed.preview or ahead_m is None else (ahead_m - centre) / m_per_V
        logs = run_arrays(arrays, state, (r_m - centre) / m_per_V, drift, noise,
                          stop_bound_V=bound_V if stop else None,
                          stop_hold=tm.settle_hold_samples if stop else 0, sensor_gain=stream.peek_gain(n),
                          preview=feed.preview, r_ahead_V=ahead)
        nd = logs["n_done"]
        stream.advance(nd)
        t = (k_abs + np.arange(nd)) * Ts
        sel = slice((-k_abs) % dec, None, dec)
        traj["t_s"].append(t[sel])
        traj["setpoint_m"].append((r_m if setpoint_m is None else setpoint_m)[:nd][sel])
        traj["position_m"].append(logs["y"][sel] * m_per_V + centre)
        for key, src in (("u_V", "u"), ("du_V", "du"), ("dhat_V", "dhat"), ("active", "active")):
            traj[key].append(logs[src][sel])
        totals["active"] += int(logs["active"].any(axis=1).sum())
        totals["iters"] += int(logs["iters"].sum())
        totals["samples"] += nd
        k_abs += nd
        return logs, t

    counts = dict.fromkeys(STATES, 0)
    start = ref[0]
    n_hold = n_engage + n_pre
    # the fed reference on the path's own clock: k < 0 before the path (engage and pre-scan),
    # the path fed early by the lead, held at its ends
    hold = reference_window(ref, -n_hold, 0, look, lead)
    logs, _ = run(np.tile(start, (n_timeout, 1)), stop=True, ahead_m=hold[:look])
    nd = logs["n_done"]
    counts["move"] = nd
    settled = nd < n_timeout or bool(np.all(np.abs(logs["y"][-tm.settle_hold_samples:] * m_per_V + centre - start)
                                           <= tm.settle_bound_m))
    run(hold[:n_hold], ahead_m=hold[n_hold:], setpoint_m=np.tile(start, (n_hold, 1)))
    counts["engage"], counts["prescan"] = n_engage, n_pre

    # the scan, block by block: per-pixel sums of the samples binned by measured position
    keys = ("row", "col", "true_row", "true_col", "planned_row", "planned_col", "height_m", "t_s")
    acc = {k: np.zeros(h * w) for k in keys}
    cnt = np.zeros(h * w)
    first = np.full(h * w, np.inf)              # when the path first reached each pixel
    err = {"m2": 0.0, "mmax": 0.0, "t2": 0.0, "tmax": 0.0}
    z_prev = None
    outside = 0
    bar = None
    if progress:
        bar = scan_bar(n_path, "scan", "sample", unit_scale=True)
    for k0 in range(0, n_path, int(block_samples)):
        k1 = min(n_path, k0 + int(block_samples))
        fed = reference_window(ref, k0, k1, look, lead)
        r_blk = ref[k0:k1]
        logs, t = run(fed[:k1 - k0], ahead_m=fed[k1 - k0:], setpoint_m=r_blk)
        ym = logs["y"] * m_per_V + centre
        yt = logs["y_true"] * m_per_V + centre
        em = np.hypot(*(r_blk - ym).T)
        et = np.hypot(*(r_blk - yt).T)
        err["m2"] += float(em @ em)
        err["t2"] += float(et @ et)
        err["mmax"] = max(err["mmax"], float(em.max()))
        err["tmax"] = max(err["tmax"], float(et.max()))
        rows_t, cols_t = yt[:, 1] / dy, yt[:, 0] / dx
        if ze.lateral_drift:       # the frame's lateral drift, which the sensor does not see
            d = zs.xy_drift(t)
            rows_t, cols_t = rows_t + d[:, 1] / dy, cols_t + d[:, 0] / dx
        hgt = ndimage.map_coordinates(z, [rows_t, cols_t], order=1, mode="nearest")
        hgt = z_follow(hgt, Ts, tm.z_bandwidth_Hz, initial_m=z_prev, descent_max_m_per_s=tm.z_descent_max_m_per_s)
        z_prev = hgt[-1]
        hgt = hgt + rng_h.standard_normal(len(hgt)) * tm.height_noise_m_rms
        if ze.coloured_noise:
            hgt = hgt + zs.noise(len(hgt))
        if ze.z_drift_m_per_s or ze.z_drift_random_walk_m_per_sqrt_s:
            hgt = hgt + zs.drift(t)
        rows_m, cols_m = ym[:, 1] / dy, ym[:, 0] / dx
        # a stage that overshoots the field measures outside the image: those samples are not kept
        inside = (rows_m >= -0.5) & (rows_m < h - 0.5) & (cols_m >= -0.5) & (cols_m < w - 0.5)
        outside += int(len(inside) - inside.sum())
        key = np.rint(rows_m[inside]).astype(np.int64) * w + np.rint(cols_m[inside]).astype(np.int64)
        for name, val in (("row", rows_m), ("col", cols_m), ("true_row", rows_t), ("true_col", cols_t),
                          ("planned_row", r_blk[:, 1] / dy), ("planned_col", r_blk[:, 0] / dx),
                          ("height_m", hgt), ("t_s", t)):
            acc[name] += np.bincount(key, weights=val[inside], minlength=h * w)
        cnt += np.bincount(key, minlength=h * w)
        new, at = np.unique(key, return_index=True)
        at = at[np.isinf(first[new])]
        first[key[at]] = t[inside][at]
        if bar is not None:
            bar.update(k1 - k0)
    if bar is not None:
        bar.close()
    counts["scan"] = n_path
    run(np.tile(ref[-1], (n_tipup, 1)))          # the lead has already brought the fed reference to the end
    counts["tipup"] = n_tipup

    hit = np.flatnonzero(cnt)
    hit = hit[np.argsort(first[hit], kind="stable")]       # acquisition order
    samples = {k: acc[k][hit] / cnt[hit] for k in keys}
    samples["target"] = np.zeros(len(hit), np.int64)
    times = {k: counts[k] * Ts for k in STATES}
    times["total"] = sum(times.values())
    trajectory = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in traj.items()}
    summary = plan.summary()
    stats = {
        "controller": kind,
        "samples": totals["samples"],
        "constraint_active_fraction": totals["active"] / max(1, totals["samples"]),
        "fgm_iterations_mean": totals["iters"] / max(1, totals["samples"] * model.n_inputs),
        "kappa": float(controller.kappa),
        "n_lost": 0,
        "move_time_median_s": counts["move"] * Ts,
        "move_time_max_s": counts["move"] * Ts,
        "trajectory_decimation": dec,
        "start_settled": bool(settled),
        "tracking_error_rms_m": float(np.sqrt(err["m2"] / n_path)),
        "tracking_error_max_m": err["mmax"],
        "tracking_error_true_rms_m": float(np.sqrt(err["t2"] / n_path)),
        "tracking_error_true_max_m": err["tmax"],
        "measured_pixels": int(len(hit)),
        "samples_outside_field": outside,
        "measured_fraction": len(hit) / (h * w),
        "z_lag_px": float(plan.speed_m_per_s / (2 * np.pi * tm.z_bandwidth_Hz) / min(dx, dy)),
        "feed": feed.summary(controller),
        "path": summary,
    }
    return ScanResult(samples, times, np.zeros(0, np.int64), np.array([counts["move"] * Ts]), trajectory, stats)
