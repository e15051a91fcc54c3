"""``afmscan plan`` and ``afmscan scan`` as library calls: a plan with its predicted
times, and a simulated scan of a specimen with its time breakdown, both on an instrument
profile (:mod:`afmscan.sim.instrument`: its timing, z loop and height errors)."""

from __future__ import annotations

import time

from .._shared.errors import InputError
from .instrument import load_instrument
from ..plan.planner import DEFAULT_SHAPE, is_continuous, plan_pattern
from .path_scan import check_nominal_speed, check_path_speed, simulate_path
from .predict import predict_times
from .raster import raster_time_s
from .scan import simulate_scan
from ..control import design_controller
from ..plan.adaptive import plan_adaptive
from ..plan.planner import check_plan_geometry
from ..stage.truth import truth_plant
from .adaptive_scan import simulate_adaptive_scan, target_time_s
from .predict import move_time_table
from .sim_budget import check_line_rate

__all__ = ["plan_job", "scan_job"]


def _plan(model, shape, size_m, pattern, fraction, seed, mupath_length_m, ordering, timing, adaptive=None,
          controller=None):
    """Any pattern's plan; a continuous path at the line rate's tip speed, checked against the stage;
    an adaptive plan as known before the scan, with the travel cost of the stage's moves."""
    if adaptive is not None and pattern != "adaptive":
        raise InputError(f"--first-round, --round-size and --no-pipeline apply to --pattern adaptive, not {pattern!r}")
    if pattern == "adaptive":
        (h, w), size2, L = check_plan_geometry(shape, size_m, "adaptive", mupath_length_m)
        t_target = target_time_s(timing, L, size2[0] / w, size2[0], model.Ts_s)
        table = move_time_table(controller, truth_plant(model), timing)
        return plan_adaptive(shape, size_m, fraction, seed, mupath_length_m, adaptive, ordering, t_target, table)
    if not is_continuous(pattern):
        return plan_pattern(shape, size_m, pattern, fraction, seed, mupath_length_m=mupath_length_m,
                            ordering=ordering)
    width = size_m if isinstance(size_m, (int, float)) else size_m[0]
    speed = timing.scan_speed_m_per_s(width)
    truth = truth_plant(model)
    check_nominal_speed(speed, timing.line_rate_Hz, model, truth, pattern)
    plan = plan_pattern(shape, size_m, pattern, fraction, seed, speed_m_per_s=speed, Ts_s=model.Ts_s)
    check_path_speed(plan, model, truth)
    return plan


def plan_job(model, shape, size_m, pattern="mupath", fraction=0.1, mupath_length_m=None, ordering="best",
             line_rate_Hz=1.0, seed=0, config=None, adaptive=None, instrument=None):
    """Plan a sub-sampled scan and predict its time per state under the MPC.

    Parameters
    ----------
    instrument : str or Instrument, optional
        The instrument profile whose timing the prediction uses (default
        :data:`afmscan.sim.instrument.DEFAULT_INSTRUMENT`; ``"ideal"``: the timing before profiles).

    Returns
    -------
    plan : ScanPlan
    summary : dict
        :meth:`ScanPlan.summary` with ``times_s`` (predicted), ``raster_time_s``,
        ``speed_up`` and ``line_rate_Hz``. An adaptive plan is its first round as the scan
        will start it and the later rounds as chosen on a flat estimate
        (:func:`afmscan.plan.adaptive.plan_adaptive`); its prediction leaves out computing
        (pipelined, it overlaps the motion).
    """
    shape = DEFAULT_SHAPE if shape is None else shape
    check_line_rate(line_rate_Hz, shape[1], model.Ts_s)
    inst = load_instrument(instrument)
    timing = inst.with_line_rate(line_rate_Hz)
    ctrl = design_controller(model, config)
    plan = _plan(model, shape, size_m, pattern, fraction, seed, mupath_length_m, ordering, timing, adaptive, ctrl)
    out = plan.summary()
    out["times_s"] = predict_times(plan, ctrl, truth_plant(model), timing)
    out["raster_time_s"] = raster_time_s(plan.shape[0], line_rate_Hz)
    out["speed_up"] = out["raster_time_s"] / out["times_s"]["total"]
    out["line_rate_Hz"] = line_rate_Hz
    out["instrument"] = {"name": inst.name, "file": inst.path}
    return plan, out


def scan_job(model, specimen, shape, pattern="mupath", fraction=0.1, mupath_length_m=None, ordering="best",
             line_rate_Hz=1.0, seed=0, controller="mpc", config=None, progress=False, adaptive=None,
             feed=None, instrument=None):
    """Plan and simulate the sub-sampled scan of a specimen on the closed-loop stage.

    Parameters
    ----------
    model : StageModel
    specimen : Specimen
        Resampled to ``shape``; its physical size is the image size.
    shape : (int, int) or None
        The scan's grid (None: the specimen's own, as ``afmscan image`` takes it).
    adaptive : AdaptiveConfig, optional
        The rounds of ``pattern="adaptive"`` (library defaults); refused for any other pattern.
    feed : ReferenceFeed, optional
        Preview and lead of the path or ramps, the adaptive rounds' too (default: neither;
        :mod:`afmscan.sim.reference_feed`).
    instrument : str or Instrument, optional
        The instrument profile: its timing (at ``line_rate_Hz``) and its height errors (default
        :data:`afmscan.sim.instrument.DEFAULT_INSTRUMENT`; ``"ideal"``: the simulation before
        profiles, bit for bit).

    Returns
    -------
    plan : ScanPlan
    result : ScanResult
    summary : dict
        Times per state and their shares, raster time, speed-up, lost targets, stats and
        the wall time of the simulation.
    """
    if adaptive is not None and pattern != "adaptive":
        raise InputError(f"--first-round, --round-size and --no-pipeline apply to --pattern adaptive, not {pattern!r}")
    shape = tuple(specimen.z_m.shape) if shape is None else shape
    spec = specimen.resampled(shape)
    inst = load_instrument(instrument)
    timing = inst.with_line_rate(line_rate_Hz)
    ctrl = design_controller(model, config)
    if pattern == "adaptive":
        check_line_rate(line_rate_Hz, shape[1], model.Ts_s)
        t0 = time.perf_counter()
        plan, res = simulate_adaptive_scan(spec.z_m, (spec.x_size_m, spec.y_size_m), ctrl, truth_plant(model), timing,
                                           controller, seed, fraction, mupath_length_m, adaptive, ordering,
                                           progress=progress, feed=feed, z_errors=inst.z)
    else:
        plan = _plan(model, shape, (spec.x_size_m, spec.y_size_m), pattern, fraction, seed, mupath_length_m, ordering,
                     timing)
        t0 = time.perf_counter()
        sim = simulate_path if getattr(plan, "continuous", False) else simulate_scan
        res = sim(plan, spec.z_m, ctrl, truth_plant(model), timing, controller, seed, progress=progress, feed=feed,
                  z_errors=inst.z)
    wall = time.perf_counter() - t0
    raster = raster_time_s(shape[0], line_rate_Hz)
    out = {**plan.summary(), "specimen": spec.source, "controller": controller, "times_s": res.times_s,
           "time_shares": {k: v / res.times_s["total"] for k, v in res.times_s.items() if k != "total"},
           "raster_time_s": raster, "speed_up": raster / res.times_s["total"], "line_rate_Hz": line_rate_Hz,
           "n_samples": int(len(res.samples["row"])), "lost_targets": res.lost_targets.tolist(),
           "stats": res.stats, "wall_time_s": wall, "instrument": {"name": inst.name, "file": inst.path}}
    if pattern == "adaptive":
        out["rounds"] = [{k: v for k, v in r.items() if k != "targets"} for r in plan.rounds["records"]]
    return plan, res, out
