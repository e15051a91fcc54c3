"""Step responses of the closed loop and their figures of merit (the paper's Figs. 5-7)."""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from .closed_loop import simulate
from .settling import is_stable, overshoot, settle_time_absolute, settle_time_relative
from .sim_budget import BYTES_PER_SAMPLE, BYTES_PER_SAMPLE_QP_LOG, check_samples, seconds_per_sample

__all__ = ["step_setpoints", "step_response", "step_report"]


def step_setpoints(model, amplitude_m, axes=("x", "y"), duration_s=0.03):
    """Setpoints of a step of ``amplitude_m`` at t = 0 on the named axes (others stay at 0)."""
    if not np.isfinite(amplitude_m) or amplitude_m == 0:
        raise InputError("the step amplitude must be a non-zero length")
    travel = model.u_max_V * min(model.dc_gains().values()) * model.sensor_m_per_V
    if abs(amplitude_m) > travel:
        raise InputError(f"a {amplitude_m * 1e6:g} um step exceeds the stage's reachable travel "
                         f"({travel * 1e6:.1f} um at +-{model.u_max_V:g} V)")
    if not duration_s > 0:
        raise InputError("the duration must be positive")
    names = model.axis_names
    for a in axes:
        if a not in names:
            raise InputError(f"unknown axis {a!r}; axes are {', '.join(names)}")
    n = int(round(duration_s / model.Ts_s))
    r = np.zeros((n, len(names)))
    for a in axes:
        r[:, names.index(a)] = amplitude_m
    return r


def step_response(controller, truth, amplitude_m, axes=("x", "y"), duration_s=0.03, kind="mpc",
                  seed=0, log_qp=False, disturb=True):
    """Simulate a step of ``amplitude_m`` metres on ``axes`` from rest.

    Returns
    -------
    ClosedLoopResult
    """
    check_samples(duration_s, controller.model.Ts_s, "--duration",
                  bytes_per_sample=BYTES_PER_SAMPLE_QP_LOG if log_qp else BYTES_PER_SAMPLE,
                  sample_seconds=seconds_per_sample(controller.config if kind == "mpc" else None))
    r = step_setpoints(controller.model, amplitude_m, axes, duration_s)
    return simulate(controller, truth, r, kind=kind, seed=seed, disturb=disturb, log_qp=log_qp)


def step_report(result, controller, amplitude_m, axes, abs_bound_m=20e-9, hold_samples=20,
                rel_fraction=0.01, noise_m_rms=None):
    """Figures of merit of a step response (what ``afmscan step --json`` prints).

    Settling times are ``None`` when the response never settles within the window.
    ``stable`` is True when every stepped axis really ends within 5 % of its step (judged
    on the true position, so that a sensor dropout is not taken for instability);
    settling times use the measured position, as the instrument does.
    ``relative_band_below_noise`` flags steps so small that the 1 % band is narrower
    than three times the sensor noise: their relative settling time measures noise.
    """
    names = result.axis_names
    settle, settle_abs, over, stable, peak = {}, {}, {}, {}, {}
    sel = [names.index(a) for a in axes]
    for a in axes:
        k = names.index(a)
        y = result.y_m[:, k]
        settle[a] = settle_time_relative(result.t_s, y, amplitude_m, 0.0, rel_fraction)
        settle_abs[a] = settle_time_absolute(result.t_s, y, amplitude_m, abs_bound_m, hold_samples)
        over[a] = overshoot(y, amplitude_m, 0.0)
        stable[a] = is_stable(result.y_true_m[:, k], amplitude_m, 0.0)
        peak[a] = float(np.max(np.abs(result.du_V[:, k])))
    active = result.active[:, sel].any(axis=1)
    return {
        "controller": result.kind,
        "amplitude_m": float(amplitude_m),
        "axes": list(axes),
        "duration_s": float(len(result.t_s) * controller.model.Ts_s),
        "settle_time_s": settle,
        "settle_time_abs_s": settle_abs,
        "settle_criteria": {"relative_fraction": rel_fraction, "abs_bound_m": abs_bound_m,
                            "abs_hold_samples": hold_samples},
        "overshoot": over,
        "stable": bool(all(stable.values())),
        "stable_per_axis": stable,
        "peak_du_V": peak,
        "du_max_V": controller.model.du_max_V,
        "constraint_active_fraction": float(active.mean()),
        "kappa": float(controller.kappa),
        "horizon": controller.config.horizon,
        "J_max": controller.config.J_max,
        "fgm_iterations_mean": float(result.iterations[:, sel].mean()),
        "final_error_m": {a: float(result.y_m[-1, names.index(a)] - amplitude_m) for a in axes},
        "relative_band_below_noise": bool(noise_m_rms is not None
                                          and rel_fraction * abs(amplitude_m) < 3 * noise_m_rms),
    }
