"""Where constraints start to matter: the step sizes of the paper's Figs. 5-7."""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from ..sim.step import step_report, step_response

__all__ = ["inactive_threshold_m", "step_sweep"]


def inactive_threshold_m(controller, truth, axes=("x", "y"), duration_s=0.03):
    """Largest step (metres) for which the linear law's moves stay inside the slew bound.

    The loop is linear while no constraint is active, so the peak ``|du|`` of a
    noise-free unit step scales with the amplitude: the threshold is
    ``du_max / (peak |du| per metre)``.
    """
    probe = 1e-7
    res = step_response(controller, truth, probe, axes, duration_s, kind="linear", disturb=False)
    if res.active.any():
        raise InputError("even a 100 nm step activates the constraints; tuning too aggressive to probe")
    peak = np.max(np.abs(res.du_V)) / probe
    return float(controller.model.du_max_V / peak)


def step_sweep(controller, truth, amplitudes_m, axes=("x", "y"), duration_s=0.06, seed=0):
    """Step responses of the MPC and the saturated linear law over a range of amplitudes.

    Returns
    -------
    dict
        ``rows`` (one per amplitude: both controllers' settle times, stability and
        constraint activity), ``inactive_threshold_m`` (constraints inactive below it: the
        two controllers are the same law) and ``linear_fails_from_m`` (smallest swept
        amplitude at which the linear law never settles on some axis while the MPC
        settles; ``None`` if none in the sweep).
    """
    rows = []
    fails = None
    for amp in amplitudes_m:
        row = {"amplitude_m": float(amp)}
        for kind in ("mpc", "linear"):
            res = step_response(controller, truth, amp, axes, duration_s, kind=kind, seed=seed)
            rep = step_report(res, controller, amp, axes, noise_m_rms=truth.config.sensor_noise_m_rms)
            row[kind] = {k: rep[k] for k in ("settle_time_s", "settle_time_abs_s", "stable",
                                             "constraint_active_fraction", "overshoot",
                                             "relative_band_below_noise")}
        mpc_ok = all(t is not None for t in row["mpc"]["settle_time_s"].values()) and row["mpc"]["stable"]
        lin_bad = (not row["linear"]["stable"]) or any(t is None for t in row["linear"]["settle_time_s"].values())
        if fails is None and mpc_ok and lin_bad:
            fails = float(amp)
        rows.append(row)
    return {"rows": rows, "inactive_threshold_m": inactive_threshold_m(controller, truth, axes),
            "linear_fails_from_m": fails, "kappa": float(controller.kappa)}
