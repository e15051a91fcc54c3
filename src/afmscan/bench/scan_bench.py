"""Scan benchmark: the hardware μ-path case of the paper's follow-up, simulated.

512 x 512 px over 5 um, 10 % μ-paths of 500 nm, scanned at the speed of a 1 Hz raster:
the real instrument needed 34 s against 512 s for the 1 Hz raster. This simulates the
same case on the default stage and prints its breakdown, the speed-up and the wall time.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..control import design_controller
from ..plan.planner import plan_scan
from ..sim.raster import raster_time_s
from ..sim.instrument import load_instrument
from ..sim.scan import simulate_scan
from ..stage.truth import truth_plant

__all__ = ["HARDWARE_TOTAL_S", "HARDWARE_RASTER_S", "grating_specimen", "bench_scan"]

HARDWARE_TOTAL_S = 34.0
HARDWARE_RASTER_S = 512.0


def grating_specimen(shape=(512, 512), size_m=5e-6, pitch_m=500e-9, depth_m=20e-9):
    """A square-hole grating (CS-20NG-like: 500 nm pitch, 20 nm deep) in metres."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    dx, dy = size_m / w, size_m * h / w / h
    holes = ((xx * dx) % pitch_m < pitch_m / 2) & ((yy * dy) % pitch_m < pitch_m / 2)
    return np.where(holes, -depth_m, 0.0)


def bench_scan(model, specimen_z_m=None, shape=(512, 512), size_m=5e-6, fraction=0.1, line_rate_Hz=1.0,
               seed=0, pattern="mupath", ordering="best", config=None, instrument=None):
    """Run the benchmark case; returns its figures (times per state, wall time, ratios).
    ``config`` is the MPC tuning (default: the library's); ``instrument`` the profile whose timing
    and z errors the scan has (:func:`afmscan.sim.instrument.load_instrument`; default the
    calibrated one, on which ``vs_hardware`` is the timing model's check)."""
    z = grating_specimen(shape, size_m) if specimen_z_m is None else specimen_z_m
    ctrl = design_controller(model, config)
    truth = truth_plant(model)
    t0 = time.perf_counter()
    plan = plan_scan(shape, size_m, pattern, fraction, seed, ordering=ordering)
    t_plan = time.perf_counter() - t0
    inst = load_instrument(instrument)
    timing = replace(inst.timing, line_rate_Hz=float(line_rate_Hz))
    t0 = time.perf_counter()
    res = simulate_scan(plan, z, ctrl, truth, timing, seed=seed, z_errors=inst.z)
    wall = time.perf_counter() - t0
    raster = raster_time_s(shape[0], line_rate_Hz)
    return {
        "case": f"{shape[0]}x{shape[1]} px, {size_m * 1e6:g} um, {fraction:.0%} {pattern}, {line_rate_Hz:g} Hz",
        "instrument": inst.name,
        "n_targets": plan.n_targets, "fraction": plan.fraction, "ordering": plan.ordering,
        "travel_m": plan.travel_m, "travel_by_ordering_m": plan.travel_by_ordering_m,
        "times_s": res.times_s, "raster_time_s": raster, "speed_up": raster / res.times_s["total"],
        "hardware_total_s": HARDWARE_TOTAL_S, "hardware_raster_s": HARDWARE_RASTER_S,
        "vs_hardware": res.times_s["total"] / HARDWARE_TOTAL_S,
        "move_time_median_s": res.stats["move_time_median_s"], "n_lost": res.stats["n_lost"],
        "plan_wall_s": t_plan, "simulation_wall_s": wall,
        "targets": {"faster_than_instrument": bool(res.times_s["total"] < HARDWARE_TOTAL_S),
                    "simulation_under_60s": bool(wall < 60.0)},
    }
