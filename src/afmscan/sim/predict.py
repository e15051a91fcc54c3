"""Predicted scan time of a plan without simulating the whole scan.

Move times come from simulated settling moves of the closed loop at a ladder of
distances (20 nm criterion, both axes moving), interpolated in log distance, plus the state
machine's ``move_overhead_s`` per target (:func:`afmscan.sim.scan.simulate_scan` holds the
stage for it); the other states follow the time model of :class:`~afmscan.sim.scan.ScanTiming`.
"""

from __future__ import annotations

import numpy as np

from .closed_loop import run_arrays
from ..stage.disturbance_stream import DisturbanceStream
from .packing import initial_state, pack_loop
from .scan import STATES, ScanTiming

__all__ = ["move_time_table", "predict_times"]


def _predict_path(plan, controller, truth, tm):
    Ts = controller.model.Ts_s
    dist = float(np.hypot(*(plan.start_m - plan.centre_m)))
    if dist > 0:
        d_tab, t_tab = move_time_table(controller, truth, tm)
        move = float(np.interp(np.log(max(dist, d_tab[0])), np.log(d_tab), t_tab))
    else:
        move = tm.settle_hold_samples * Ts
    times = {"move": move, "engage": round(tm.engage_s / Ts) * Ts, "prescan": tm.prescan_samples * Ts,
             "scan": plan.n_samples * Ts, "tipup": round(tm.tipup_s / Ts) * Ts}
    times["total"] = sum(times[k] for k in STATES)
    return times


def move_time_table(controller, truth, timing=None, distances_m=None, seed=0, kind="mpc"):
    """Settling time of a move against its length (both axes move ``d / sqrt(2)``).

    Returns
    -------
    distances_m, times_s : ndarray
    """
    tm = timing or ScanTiming()
    d = np.asarray(distances_m if distances_m is not None else np.geomspace(10e-9, 7e-6, 12), float)
    model = controller.model
    arrays = pack_loop(controller, truth, kind)
    n_max = int(round(tm.move_timeout_s / model.Ts_s))
    bound = np.full(2, tm.settle_bound_m / model.sensor_m_per_V)
    times = []
    for dist in d:
        state = initial_state(arrays)
        stream = DisturbanceStream(truth, seed)
        drift, noise = stream.peek(n_max)
        r = np.full((n_max, 2), dist / np.sqrt(2) / model.sensor_m_per_V)
        logs = run_arrays(arrays, state, r, drift, noise, stop_bound_V=bound, stop_hold=tm.settle_hold_samples)
        times.append(logs["n_done"] * model.Ts_s)
    return d, np.array(times)


def predict_times(plan, controller, truth, timing=None):
    """Predicted seconds per state of ``plan`` (and ``total``); a continuous path
    (:class:`~afmscan.plan.paths.PathPlan`) has one move, engage and tip-up, and its trace."""
    tm = timing or ScanTiming()
    if getattr(plan, "continuous", False):
        return _predict_path(plan, controller, truth, tm)
    Ts = controller.model.Ts_s
    d_tab, t_tab = move_time_table(controller, truth, tm)
    starts, ends = plan.starts_m, plan.ends_m
    prev = np.vstack([plan.centre_m, ends[:-1]]) if plan.n_targets else np.zeros((0, 2))
    dist = np.hypot(*(starts - prev).T) if plan.n_targets else np.zeros(0)
    move = np.interp(np.log(np.maximum(dist, d_tab[0])), np.log(d_tab), t_tab)
    n = plan.n_targets
    overhead = n * round(tm.move_overhead_s / Ts) * Ts
    lengths = plan.segments[:, 2] if n else np.zeros(0)
    points = lengths == 1
    speed = tm.scan_speed_m_per_s(plan.size_m[0])
    scan = np.where(points, tm.point_dwell_samples * Ts,
                    (np.maximum(2, np.ceil((lengths - 1) * plan.pixel_size_m[1] / speed / Ts) + 1)) * Ts)
    times = {"move": float(move.sum()) + overhead,
             "engage": n * round(tm.engage_s / Ts) * Ts,
             "prescan": n * tm.prescan_samples * Ts,
             "scan": float(scan.sum()),
             "tipup": n * round(tm.tipup_s / Ts) * Ts}
    times["total"] = sum(times[k] for k in STATES)
    return times
