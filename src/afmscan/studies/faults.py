"""Faults in the simulated hardware, and the model mismatch the controller tolerates.

Each case changes the truth plant (:class:`~afmscan.stage.truth.TruthConfig`) while the
controller keeps its design on the nominal model, then runs a step and a short μ-path
scan. A run never hides a fault: a step that does not settle says so (``settle_time_s``
is ``None``, ``stable`` False), and a scan lists the targets it lost.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..plan.planner import plan_scan
from ..stage.truth import TruthConfig, truth_plant
from ..sim.scan import ScanTiming, simulate_scan
from ..sim.step import step_report, step_response

__all__ = ["FAULT_CASES", "run_fault_case", "mismatch_margins", "fault_study"]

_BASE = TruthConfig()

#: name -> TruthConfig of the fault (all else the default truth plant)
FAULT_CASES = {
    "nominal": _BASE,
    "resonances +10 %": replace(_BASE, resonance_shift=0.10),
    "resonances -10 %": replace(_BASE, resonance_shift=-0.10),
    "resonances +20 %": replace(_BASE, resonance_shift=0.20),
    "resonances -20 %": replace(_BASE, resonance_shift=-0.20),
    "gain +20 %": replace(_BASE, gain_error=0.20),
    "gain -20 %": replace(_BASE, gain_error=-0.20),
    "delay +1 sample": replace(_BASE, extra_delay_samples=1),
    "delay +2 samples": replace(_BASE, extra_delay_samples=2),
    "delay +4 samples": replace(_BASE, extra_delay_samples=4),
    "drift x20": replace(_BASE, drift_rate_m_per_s=40e-9, drift_random_walk_m_per_sqrt_s=20e-9),
    "sensor spikes (200 nm, 20/s)": replace(_BASE, spike_rate_per_s=20.0),
    "sensor dropouts (0.4 ms, 5/s)": replace(_BASE, dropout_rate_per_s=5.0),
}


def _grating(n, period_px):
    yy, xx = np.mgrid[0:n, 0:n]
    return np.where(((xx % period_px) < period_px // 2) & ((yy % period_px) < period_px // 2), -20e-9, 0.0)


def run_fault_case(controller, config, step_m=5e-6, scan_shape=(64, 64), scan_size_m=1.25e-6, seed=0):
    """Step response and a small μ-path scan on a truth plant with ``config``."""
    truth = truth_plant(controller.model, config)
    axes = controller.model.axis_names
    res = step_response(controller, truth, step_m, axes, 0.04, seed=seed)
    rep = step_report(res, controller, step_m, axes)
    plan = plan_scan(scan_shape, scan_size_m, "mupath", 0.1, seed, mupath_length_m=scan_size_m / 8)
    scan = simulate_scan(plan, _grating(scan_shape[0], 16), controller, truth, ScanTiming(), seed=seed)
    return {
        "step_settle_time_s": rep["settle_time_s"], "step_settle_time_abs_s": rep["settle_time_abs_s"],
        "step_stable": rep["stable"], "step_overshoot": rep["overshoot"],
        "scan_total_s": scan.times_s["total"], "scan_lost_targets": scan.lost_targets.tolist(),
        "scan_move_time_max_s": scan.stats["move_time_max_s"],
    }


def _tolerates(controller, config, step_m, seed):
    truth = truth_plant(controller.model, config)
    axes = controller.model.axis_names
    res = step_response(controller, truth, step_m, axes, 0.04, seed=seed)
    rep = step_report(res, controller, step_m, axes)
    return rep["stable"] and all(t is not None for t in rep["settle_time_abs_s"].values())


def mismatch_margins(controller, step_m=5e-6, seed=0):
    """Largest mismatch of each kind for which a step still settles (20 nm) and stays stable.

    Scans gain error and resonance shift in 5 % steps up to +-50 %, and extra delay in
    samples up to 10, each from the nominal outward; returns the last value that passes
    in each direction.
    """
    out = {}
    for name, field, values in (
        ("gain_error", "gain_error", np.arange(0.05, 0.51, 0.05)),
        ("resonance_shift", "resonance_shift", np.arange(0.05, 0.51, 0.05)),
    ):
        lim = {}
        for sign, key in ((1, "up"), (-1, "down")):
            ok = 0.0
            for v in values:
                if not _tolerates(controller, replace(_BASE, **{field: sign * float(v)}), step_m, seed):
                    break
                ok = sign * float(v)
            lim[key] = round(ok, 2)
        out[name] = lim
    ok = 0
    for d in range(1, 11):
        if not _tolerates(controller, replace(_BASE, extra_delay_samples=d), step_m, seed):
            break
        ok = d
    out["extra_delay_samples"] = ok
    return out


def fault_study(controller, seed=0, margins=True):
    """Every case of :data:`FAULT_CASES` and, optionally, the mismatch margins."""
    cases = {name: run_fault_case(controller, cfg, seed=seed) for name, cfg in FAULT_CASES.items()}
    return {"cases": cases, "margins": mismatch_margins(controller, seed=seed) if margins else None}
