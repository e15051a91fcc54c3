"""The adaptive μ-path scan: rounds of μ-paths, each chosen from the data measured so far.

One closed-loop stage runs through every round (:class:`afmscan.sim.scan.TargetScan`: the
same move / engage / prescan / scan / tip-up state machine as any target plan, the stage's
state, disturbances, clock and samples carried from one round to the next). Between rounds a
fast reconstruction of the samples so far on a grid twice as coarse (:func:`fast_estimate`: by
default the GMRF posterior with its std, 8 perturbation draws, its range and smoothing fitted on
the first round with data and kept; rule ``erd``: the thin plate, loose tolerance) gives the
activity map (and the std), and
:func:`afmscan.plan.adaptive.select_mupaths` chooses and :func:`~afmscan.plan.adaptive.order_round`
orders the next round's μ-paths from where the stage will be. Before that, unless
``AdaptiveConfig(activity_test=False)``, the two halves of the samples (by μ-path) are estimated
alone and :func:`afmscan.plan.adaptive.activity_test` checks that the activity predicts the
other half's measured slopes; if it does not, the round is allocated as the a-priori rounds
are (spread out), whatever the rule.

Time accounting
---------------
Travel, engage, prescan, scan and tip-up are simulated as for any plan. The computing of a
round's choice (estimate + selection + ordering) is timed with the process CPU clock
(``time.process_time``: on a shared machine it counts this process's work, not other jobs'
waiting) and:

* **pipelined** (default): the choice of round ``k + 1`` is computed while round ``k`` is
  scanned, from the data of the rounds up to ``k - 1`` (round ``k``'s μ-paths count as
  planned, so the new ones keep away from them). It costs nothing unless it takes longer than
  round ``k``; the excess, if any, is a wait of the stage, charged as ``compute``. The first
  share of the budget is then scanned as two a-priori rounds so that the first choice from data
  has a round to overlap with.
* **not pipelined**: the stage waits, tip up, while round ``k + 1`` is chosen from all data so
  far; every such wait is charged as ``compute``.

A wait is added to the total time but not simulated as a hold of the loop (so that a seeded
run's samples repeat exactly whatever the machine's speed): during it the stage would hold its
position in closed loop with the tip up. The a-priori rounds are planned before the scan starts,
like a fixed plan, and are not charged.
"""

from __future__ import annotations

import time
from dataclasses import asdict, replace

import numpy as np
from scipy import ndimage

from .._shared.errors import InputError
from ..plan.adaptive import (AdaptiveConfig, activity_map, activity_test, adaptive_budget, order_round,
                             round_schedule, select_mupaths, round_seed, split_halves)
from ..plan.grid import ScanPlan, check_plan_geometry
from .scan import (STATES, ScanTiming, TargetScan, check_reach, check_specimen, default_decimation)
from ..recon.api import reconstruct
from .predict import move_time_table
from .progress import scan_bar
from .sim_budget import check_line_rate, check_scan_budget, scan_sample_counts, seconds_per_sample

__all__ = ["simulate_adaptive_scan", "fast_estimate", "target_time_s"]

#: A coarse estimate grid is used only if its short side keeps at least this many pixels.
MIN_COARSE_SIDE = 16


def fast_estimate(values, rows, cols, shape, method="tps", downsample=2, tol=1e-4, *, return_std=False,
                  n_samples=8, hyper=None, seed=0):
    """A fast estimate of the image from the samples so far (intermediate rounds only).

    The samples are placed on a grid ``downsample`` times coarser (fine pixel ``i`` at coarse
    ``(i - (f - 1)/2) / f``), reconstructed there by ``method`` (``tps`` and ``gmrf`` to relative
    tolerance ``tol``), and the result is interpolated back (bilinear) to ``shape``.

    With ``return_std`` (``method="gmrf"`` only) also the GMRF posterior std (``n_samples``
    perturbation draws, seeded by ``seed``), interpolated the same way, and the hyper-parameters
    used: ``hyper`` (``range_px`` and ``smoothing`` on the coarse grid) when given, else the
    marginal-likelihood fit's, to be passed back for the next round.

    Returns
    -------
    ndarray (rows, cols)
        Metres; with ``return_std`` a tuple ``(estimate, std, hyper)``.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.add.outer(np.linspace(0, 1, 40), np.zeros(40))
    >>> r, c = np.nonzero(np.random.default_rng(0).random(z.shape) < 0.2)
    >>> est, sd, hyper = fast_estimate(z[r, c], r, c, z.shape, "gmrf", 1, return_std=True)
    >>> est.shape == sd.shape == z.shape, sorted(hyper)
    (True, ['range_px', 'smoothing'])
    """
    if return_std and method != "gmrf":
        raise InputError(f"the estimate's std needs method gmrf, got {method!r}")
    h, w = shape
    f = int(downsample)
    if f > 1 and min(h, w) // f < MIN_COARSE_SIDE:
        f = 1
    hc, wc = -(-h // f), -(-w // f)
    off = (f - 1) / 2.0
    params = {"tol": float(tol)} if method in ("tps", "gmrf") else {}
    if method == "gmrf":
        # the raw posterior std: std_slope's weights were chosen on it (and the held-out calibration
        # would cost a refit per round)
        params.update({"n_samples": int(n_samples), "seed": int(seed), "calibrate_sigma": False, **(hyper or {})})
    rows_c = (np.asarray(rows, float) - off) / f
    cols_c = (np.asarray(cols, float) - off) / f
    res = reconstruct(np.asarray(values, float), rows_c, cols_c, (hc, wc), method=method, return_info=return_std,
                      **params)
    if not return_std:
        return _upsample(res, (h, w), f)
    fitted = {"range_px": float(res.params["range_px"]), "smoothing": float(res.params["smoothing"])}
    return _upsample(res.image, (h, w), f), _upsample(res.uncertainty_m, (h, w), f), fitted


def _upsample(coarse, shape, f):
    """Bilinear interpolation of a ``f`` times coarser grid back to ``shape``."""
    if f == 1:
        return coarse
    h, w = shape
    off = (f - 1) / 2.0
    gr, gc = np.meshgrid((np.arange(h) - off) / f, (np.arange(w) - off) / f, indexing="ij")
    return ndimage.map_coordinates(coarse, [gr, gc], order=1, mode="nearest")


def target_time_s(timing, length_px, pixel_m, width_m, Ts_s):
    """Seconds of one μ-path of ``length_px`` apart from its move: engage, prescan, scan, tip-up
    (as :class:`~afmscan.sim.scan.TargetScan` runs them)."""
    speed = timing.scan_speed_m_per_s(width_m)
    n_scan = max(2, int(np.ceil((length_px - 1) * pixel_m / speed / Ts_s)) + 1)
    return (round(timing.engage_s / Ts_s) + timing.prescan_samples + n_scan + round(timing.tipup_s / Ts_s)) * Ts_s


_MOVES = {}


def _move_table(controller, truth, timing):
    """:func:`afmscan.sim.predict.move_time_table` of this stage, computed once per controller, plant and timing."""
    key = (id(controller), id(truth), repr(timing))
    hit = _MOVES.get(key)
    if hit is None or hit[0] is not controller or hit[1] is not truth:
        if len(_MOVES) >= 8:
            _MOVES.clear()
        hit = _MOVES[key] = (controller, truth, move_time_table(controller, truth, timing))
    return hit[2]


_WARM = set()


def _warm_up(cfg):
    """Load the estimator's compiled kernels once per process, before the scan (untimed: start-up of
    the instrument's software, not a cost of each round)."""
    key = (cfg.estimator, cfg.slope_estimator, cfg.estimate_downsample)
    if key in _WARM:
        return
    g = np.linspace(0.0, 1.0, 64)
    zz = np.add.outer(g, g ** 2)
    r, c = np.nonzero(np.random.default_rng(0).random((64, 64)) < 0.2)
    fast_estimate(zz[r, c], r, c, (64, 64), cfg.estimator, cfg.estimate_downsample, cfg.estimate_tol,
                  return_std=cfg.rule == "std_slope", n_samples=cfg.estimate_std_samples)
    if cfg.slope_estimator != cfg.estimator:
        fast_estimate(zz[r, c], r, c, (64, 64), cfg.slope_estimator, cfg.estimate_downsample, cfg.estimate_tol)
    _WARM.add(key)


def _activity_evidence(cfg, values, rows, cols, target, shape, hyper, seed):
    """:func:`afmscan.plan.adaptive.activity_test` of the samples so far: each half (by μ-path)
    estimated alone by the estimator of the activity (the GMRF with the hyper-parameters already
    fitted, mean only)."""
    first = split_halves(target)
    ests = []
    for half in (first, ~first):
        if half.sum() < 3:
            return {"r": 0.0, "threshold": None, "n_eff": 0.0, "predictive": False}     # too few to test
        ests.append(fast_estimate(values[half], rows[half], cols[half], shape, cfg.slope_estimator, cfg.estimate_downsample,
                                  cfg.estimate_tol, n_samples=cfg.estimate_std_samples, hyper=hyper, seed=seed))
    return activity_test(ests, values, rows, cols, target, cfg.activity_sigma_px, cfg.activity_test_z)


class _Budget:
    """The nominal plan's facts :func:`afmscan.sim.sim_budget.scan_sample_counts` needs."""

    def __init__(self, shape, size_m, n, length_px):
        self.shape, self.size_m, self.n_targets = shape, size_m, n
        self.pixel_size_m = (size_m[1] / shape[0], size_m[0] / shape[1])
        self.segments = np.tile(np.array([[0, 0, length_px]], np.int64), (n, 1))


def simulate_adaptive_scan(specimen_z_m, size_m, controller, truth, timing=None, kind="mpc", seed=0, fraction=0.1,
                           mupath_length_m=None, config=None, ordering="best", progress=False,
                           keep_estimates=True, decimate=None, clock=time.process_time, feed=None, z_errors=None):
    """Simulate an adaptive μ-path scan of a specimen (module docstring).

    Parameters
    ----------
    specimen_z_m : ndarray (rows, cols)
        Heights in metres; its grid is the scan's.
    size_m : float or (float, float)
        Physical width (and height) of the image.
    controller : StageController
    truth : TruthPlant
    timing : ScanTiming, optional
    kind : {"mpc", "linear"}
    seed : int
        Seeds the disturbances, the height noise and the rule's tie-breaking.
    fraction : float
        Share of the pixels measured: the same number of μ-paths as the fixed μ-path plan.
    mupath_length_m : float, optional
        μ-path length, metres (default: the planner's share of the width).
    config : AdaptiveConfig, optional
        Round sizes, pipelining, the rule's parameters (library defaults).
    ordering : str
        Visit order within a round (``best``: the shortest of every ordering).
    progress : bool
    keep_estimates : bool
        Keep each round's intermediate estimate (for the figure and the recording).
    decimate : int, optional
        Trajectory decimation (default: about 200 000 samples kept).
    clock : callable
        The clock that times each round's computing (default the process CPU time).
    feed : ReferenceFeed, optional
        Preview and lead of every round's ramps (:mod:`afmscan.sim.reference_feed`; default
        neither). The rounds' choice does not depend on it except through the data measured.
    z_errors : ZErrors, optional
        The instrument's height errors (:mod:`afmscan.sim.z_errors`; default none).

    Returns
    -------
    plan : ScanPlan
        Pattern ``"adaptive"``: every μ-path in visit order, the measured mask, and ``rounds``
        (``round_of_target``, ``counts``, ``config``, ``records``: per round its targets, the
        rounds whose data chose it, simulated start and end, CPU seconds of its choice, the
        wait charged; ``estimates``: the intermediate estimates, metres, or None).
    result : ScanResult
        As :func:`~afmscan.sim.scan.simulate_scan`, with ``samples["round"]``,
        ``trajectory["round"]``, ``times_s["compute"]`` (the waits) and ``stats["adaptive"]``.
    """
    cfg = config or AdaptiveConfig()
    if not isinstance(cfg, AdaptiveConfig):
        raise InputError("config must be an AdaptiveConfig")
    tm = timing or ScanTiming()
    z0 = np.asarray(specimen_z_m, float)
    if z0.ndim != 2:
        raise InputError(f"the specimen must be a 2-D height map, got shape {z0.shape}")
    (h, w), size_m, L = check_plan_geometry(z0.shape, size_m, "adaptive", mupath_length_m)
    z = check_specimen(z0, (h, w))
    seed = int(seed)
    model = controller.model
    Ts = model.Ts_s
    check_reach(model, size_m)

    check_line_rate(tm.line_rate_Hz, w, Ts)
    n_total = adaptive_budget((h, w), fraction, L)
    nominal = _Budget((h, w), size_m, n_total, L)
    n_all, n_long = scan_sample_counts(nominal, tm, Ts)
    check_scan_budget(n_all, n_long, f"an adaptive scan of {n_total} μ-paths at --line-rate {tm.line_rate_Hz:g} Hz "
                                     f"({n_all * Ts:.3g} s simulated)",
                      seconds_per_sample(controller.config if kind == "mpc" else None))
    counts = round_schedule(n_total, cfg.first_round, cfg.round_size, cfg.pipelined)
    dy, dx = size_m[1] / h, size_m[0] / w
    t_target = target_time_s(tm, L, dx, size_m[0], Ts)
    move_table = _move_table(controller, truth, tm)
    speed = tm.scan_speed_m_per_s(size_m[0])
    n_est = n_total * (300 + int(round(tm.engage_s / Ts)) + int(tm.prescan_samples) + int(round(tm.tipup_s / Ts))) \
        + int(n_total * (L - 1) * dx / speed / Ts)
    dec = int(decimate) if decimate else default_decimation(n_est)
    scanner = TargetScan((h, w), size_m, z, controller, truth, tm, kind, seed, dec, feed=feed, z_errors=z_errors)
    bar = None
    if progress:
        bar = scan_bar(n_total, "adaptive scan", "target")

    _warm_up(cfg)
    measured = np.zeros((h, w), bool)
    flat = np.ones((h, w))
    origin_m = scanner.centre.copy()
    records, estimates, segs_all, round_of = [], [], [], []
    n_samples_after = []          # samples measured by the end of each round
    wait_total = cpu_total = 0.0
    hyper = None                  # the GMRF's range and smoothing, fitted on the first data round
    for k, cnt in enumerate(counts):
        n_data = k - cfg.lag      # rounds [0, n_data) feed this round's choice
        c0 = clock()
        est = None
        used_samples = 0
        if n_data > 0:
            used_samples = n_samples_after[n_data - 1]
        std = d_data = test = None
        if used_samples >= 3:
            s = scanner.samples_so_far()
            v, r_s, c_s = (s[key][:used_samples] for key in ("height_m", "row", "col"))
            if cfg.rule == "std_slope":
                est, std, hyper = fast_estimate(v, r_s, c_s, (h, w), cfg.estimator, cfg.estimate_downsample,
                                                cfg.estimate_tol, return_std=True, n_samples=cfg.estimate_std_samples,
                                                hyper=hyper, seed=round_seed(seed, k)[0])
                data = np.zeros((h, w), bool)
                for r, c, n in np.concatenate(segs_all[:n_data]):
                    data[r, c:c + n] = True
                d_data = ndimage.distance_transform_edt(~data)
                if cfg.slope_estimator != cfg.estimator:       # the slope from another estimate
                    est = fast_estimate(v, r_s, c_s, (h, w), cfg.slope_estimator, cfg.estimate_downsample,
                                        cfg.estimate_tol)
            else:
                est = fast_estimate(v, r_s, c_s, (h, w), cfg.slope_estimator, cfg.estimate_downsample, cfg.estimate_tol)
            act = activity_map(est, cfg.activity_sigma_px, cfg.activity_floor)
            if cfg.activity_test:
                test = _activity_evidence(cfg, v, r_s, c_s, s["target"][:used_samples], (h, w), hyper,
                                          round_seed(seed, k)[0])
                if not test["predictive"]:
                    act, std, d_data = flat, None, None          # not evidence: allocate as before any data
        else:
            act = flat
        segs = select_mupaths(measured, act, cnt, L, alpha=cfg.alpha, origin_px=(origin_m[1] / dy, origin_m[0] / dx),
                              pixel_size_m=(dy, dx), target_time_s=t_target, move_table=move_table,
                              travel_weight=cfg.travel_weight, seed=round_seed(seed, k), std=std,
                              std_distance_px=d_data, std_power=cfg.std_power,
                              area_power=cfg.std_area_power)
        segs, used, travel = order_round(segs, (h, w), size_m, origin_m, ordering)
        compute = float(clock() - c0)
        a_priori = used_samples < 3
        if a_priori:
            wait = 0.0                                   # planned before the scan, like a fixed plan
        elif cfg.pipelined:
            prev = records[k - 1]
            wait = max(0.0, compute - (prev["t_end_s"] - prev["t_start_s"]))
        else:
            wait = compute
        if not a_priori:
            cpu_total += compute
        wait_total += wait
        t_start = scanner.t_s
        rng = scanner.scan(segs, bar)
        for r, c, n in segs:
            measured[r, c:c + n] = True
        if len(segs):
            origin_m = np.array([(segs[-1, 1] + segs[-1, 2] - 1) * dx, segs[-1, 0] * dy])
        n_samples_after.append(sum(len(v) for v in scanner.samples["row"]))
        records.append({"round": k, "n_targets": int(len(segs)), "targets": [rng.start, rng.stop],
                        "a_priori": bool(a_priori), "data_rounds": max(0, n_data), "n_samples_used": int(used_samples),
                        "t_start_s": float(t_start), "t_end_s": float(scanner.t_s), "compute_s": compute,
                        "wait_s": float(wait), "ordering": used, "travel_m": float(travel),
                        "activity_test": test})
        estimates.append(est if keep_estimates else None)
        segs_all.append(segs)
        round_of.append(np.full(len(segs), k, np.int64))
    if bar is not None:
        bar.close()
    res = scanner.result()
    segs = np.concatenate(segs_all) if segs_all else np.zeros((0, 3), np.int64)
    round_of_target = np.concatenate(round_of) if round_of else np.zeros(0, np.int64)
    samples = dict(res.samples)
    samples["round"] = round_of_target[samples["target"]] if len(samples["target"]) else np.zeros(0, np.int64)
    traj = dict(res.trajectory)
    starts = np.array([r["t_start_s"] for r in records])
    traj["round"] = (np.searchsorted(starts, np.asarray(traj["t_s"], float), side="right") - 1).clip(0).astype(np.int16)
    times = {k: res.times_s[k] for k in STATES}
    times["compute"] = wait_total
    times["total"] = sum(times.values())
    stats = dict(res.stats)
    margins = [records[r["round"] - 1]["t_end_s"] - records[r["round"] - 1]["t_start_s"] - r["compute_s"]
               for r in records if not r["a_priori"] and cfg.pipelined]
    stats["adaptive"] = {
        "n_rounds": len(records), "counts": counts, "pipelined": cfg.pipelined,
        "n_budget": n_total, "n_unplaced": n_total - int(len(segs)),
        "compute_cpu_s": cpu_total, "wait_s": wait_total,
        "compute_per_round_s": [r["compute_s"] for r in records if not r["a_priori"]],
        "overlap_margin_min_s": float(min(margins)) if margins else None,
        "rule": cfg.rule,
        "activity_test": [None if r["activity_test"] is None else
                          {"r": r["activity_test"]["r"], "threshold": r["activity_test"]["threshold"],
                           "predictive": r["activity_test"]["predictive"]} for r in records if not r["a_priori"]],
        "n_rounds_spread_fallback": sum(1 for r in records if r["activity_test"] is not None
                                        and not r["activity_test"]["predictive"]),
        "estimate": f"{cfg.estimator} on a {cfg.estimate_downsample}x coarser grid, tol {cfg.estimate_tol:g}"
                    + (f"; slope from {cfg.slope_estimator}" if cfg.slope_estimator != cfg.estimator else ""),
        "estimate_hyper": hyper,
        "config": asdict(cfg),
    }
    travel_total = float(sum(r["travel_m"] for r in records))
    counts_done = [r["n_targets"] for r in records]
    name = "per round: " + "/".join(sorted({r["ordering"] for r in records}))
    plan = ScanPlan((h, w), size_m, "adaptive", float(fraction), segs, measured, name, travel_total,
                    {name: travel_total}, seed,
                    {"round_of_target": round_of_target, "counts": counts_done, "config": asdict(cfg),
                     "known_rounds": 1 + cfg.lag, "records": records, "estimates": estimates})
    result = replace(res, samples=samples, trajectory=traj, times_s=times, stats=stats)
    return plan, result
