"""``afmscan bench phase``: the phase-transition grid run, fitted, checked and written.

:func:`run_phase` runs the δ columns of :mod:`afmscan.bench.phase_transition` through a
:class:`~afmscan._shared.sweeps.SweepRunner` and fits each column's 50 % point
(:func:`fit_logistic`); :func:`bench_phase` adds the Donoho–Tanner reference
(:mod:`afmscan.bench.donoho_tanner`), the real maps' DCT compressibility
(:mod:`afmscan.bench.phase_real`) with the smallest δ each (pattern, method) serves them from,
and the check of random sampling + ``bp`` against the Donoho–Tanner curve
(:func:`dt_check`). :func:`write_phase_outputs` writes ``phase.json`` and the figures
(:mod:`afmscan.viz.phase_figure`) into one folder, whole or not at all.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict

import numpy as np

from .phase_transition import KeyedColumn, STOP_AFTER, case_for_key, column_key_extra, phase_cases, solver_settings
from .._shared.errors import InputError
from .._shared.fileio import atomic_dir, check_output, write_text
from .._shared.jsonutil import json_default
from ..viz.phase_figure import plot_phase_curves, plot_phase_maps, plot_phase_probability
from .donoho_tanner import dt_curve, dt_rho
from .phase_families import DCT_MAX_REL_ERR, PWC_MIN_PSNR_DB
from .phase_real import maps_compressibility
import json
import os
from scipy.optimize import minimize

__all__ = ["fit_logistic", "run_phase", "dt_check", "serving_delta", "bench_phase", "write_phase_outputs",
           "format_summary", "PHASE_FILES", "DT_CHECK"]

#: The files :func:`write_phase_outputs` writes.
PHASE_FILES = ("phase.json", "phase.png", "phase-probability.png", "phase-maps.png")
#: The issue's check: random sampling + ``bp`` within 0.05 in ρ of the Donoho–Tanner curve over δ in [0.1, 0.5].
DT_CHECK = {"pattern": "random", "method": "bp", "delta_range": (0.1, 0.5), "max_abs_drho": 0.05}
#: The fitted transition is at least this many cells wide (10 % to 90 %): the grid cannot resolve a sharper one.
MIN_WIDTH_CELLS = 1.0


def fit_logistic(rho, successes, trials):
    """The 50 % point of ``p(ρ) = 1 / (1 + exp(s (ρ - ρ50)))`` fitted by binomial maximum likelihood.

    The slope is bounded so that the 10 %-90 % width ``2 ln 9 / s`` is at least one cell
    (the median spacing of ``rho``): with a few trials per cell the data are often
    (quasi-)separated, the unbounded likelihood then grows without limit as ``s`` does, and
    ρ50 slides to the edge of the partly successful cell. Completely separated cells
    (every cell all-success or all-fail, one boundary) give the midpoint of the boundary.

    Parameters
    ----------
    rho, successes, trials : array_like
        The cells that ran.

    Returns
    -------
    dict
        ``rho50`` and ``slope`` (None when every cell succeeded or every cell failed, or the
        fitted ρ50 falls outside the cells' range), ``status``: ``"fit"``, ``"step"``,
        ``"all-success"``, ``"all-fail"`` or ``"outside"``.

    Examples
    --------
    >>> r = fit_logistic([0.1, 0.2, 0.3, 0.4], [10, 10, 0, 0], [10, 10, 10, 10])
    >>> r["status"], round(r["rho50"], 3)
    ('step', 0.25)
    >>> fit_logistic([0.1, 0.2], [0, 0], [5, 5])["status"]
    'all-fail'
    """
    rho = np.asarray(rho, float)
    s = np.asarray(successes, float)
    t = np.asarray(trials, float)
    order = np.argsort(rho)
    rho, s, t = rho[order], s[order], t[order]
    p = s / t
    if np.all(p == 1.0):
        return {"rho50": None, "slope": None, "status": "all-success"}
    if np.all(p == 0.0):
        return {"rho50": None, "slope": None, "status": "all-fail"}
    spacing = float(np.median(np.diff(rho))) if rho.size > 1 else 1e-3
    spacing = max(spacing, 1e-6)
    s_max = 2.0 * math.log(9.0) / (MIN_WIDTH_CELLS * spacing)
    if np.all((p == 0.0) | (p == 1.0)):
        ones, zeros = rho[p == 1.0], rho[p == 0.0]
        if ones.max() < zeros.min():
            nxt = zeros[zeros > ones.max()].min()
            return {"rho50": 0.5 * (float(ones.max()) + float(nxt)), "slope": s_max, "status": "step"}
    above = np.flatnonzero(p < 0.5)
    r0 = float(rho[above[0]]) if above.size else float(rho[-1])

    def nll(theta):
        r50, u = theta
        slope = s_max / (1.0 + math.exp(-u))               # in (0, s_max)
        z = slope * (rho - r50)
        # log p = -log(1 + e^z), log (1 - p) = z - log(1 + e^z)
        l1p = np.logaddexp(0.0, z)
        return float(np.sum(s * l1p + (t - s) * (l1p - z)))

    starts = [(r0, u) for u in (-3.0, 0.0, 3.0)]
    best = min((minimize(nll, list(x0), method="Nelder-Mead",
                         options={"xatol": 1e-7, "fatol": 1e-10, "maxiter": 4000}) for x0 in starts),
               key=lambda r: r.fun)
    r50 = float(best.x[0])
    slope = float(s_max / (1.0 + math.exp(-best.x[1])))
    if not (rho.min() <= r50 <= rho.max()):
        return {"rho50": None, "slope": slope, "status": "outside"}
    return {"rho50": r50, "slope": slope, "status": "fit"}


def _fit_column(col):
    ran = [c for c in col["cells"] if c["ran"]]
    if not ran:
        return {"rho50": None, "slope": None, "status": "unreachable"}
    return fit_logistic([c["rho"] for c in ran], [c["successes"] for c in ran], [c["trials"] for c in ran])


def run_phase(cfg, runner):
    """Run the grid of ``cfg`` with a :class:`~afmscan._shared.sweeps.SweepRunner` and fit every column.

    Returns
    -------
    dict
        ``config``, ``families``, ``solver_settings``, ``criteria``, ``stop_after``, ``cases``:
        ``{pattern: {method: [column, ...]}}`` with each column's cells and fit, ``cache``
        (the runner's stats) and ``wall_s``.
    """
    cases = phase_cases(cfg)
    t0 = time.perf_counter()
    results = runner(KeyedColumn(), [case_for_key(c) for c in cases], key_extra=column_key_extra())
    wall = time.perf_counter() - t0
    out = {}
    for case, col in zip(cases, results):
        col = dict(col)
        col["delta_target"] = case["delta"]
        col["fit"] = _fit_column(col)
        out.setdefault(case["pattern"], {}).setdefault(case["method"], []).append(col)
    conf = asdict(cfg)
    conf.pop("extra", None)
    return {"config": conf,
            "families": {m: cfg.family_of(m) for m in cfg.methods},
            "solver_settings": {m: {k: (np.dtype(v).name if k == "dtype" else v)
                                    for k, v in solver_settings(m, cfg.iterations).items()} for m in cfg.methods},
            "criteria": {"dct": f"relative l2 error <= {DCT_MAX_REL_ERR:g}",
                         "pwc": f"PSNR >= {PWC_MIN_PSNR_DB:g} dB (peak = the true image's range)"},
            "stop_after": STOP_AFTER, "cases": out, "cache": dict(runner.last_stats), "wall_s": wall}


def dt_check(result, pattern=DT_CHECK["pattern"], method=DT_CHECK["method"], delta_range=DT_CHECK["delta_range"],
             max_abs_drho=DT_CHECK["max_abs_drho"]):
    """How far ``pattern`` + ``method``'s fitted 50 % points lie from the Donoho–Tanner curve.

    Parameters
    ----------
    result : dict
        From :func:`run_phase`.
    pattern, method : str
    delta_range : (float, float)
        The δ (measured m/n of the column) the check covers.
    max_abs_drho : float
        The largest allowed ``|ρ50 - ρ_DT(δ)|``.

    Returns
    -------
    dict or None
        None when the case was not run. Else ``columns`` (δ, ρ50, ρ_DT, Δρ of each column in
        range), ``max_abs_drho``, ``mean_drho`` (signed: below the curve is negative),
        ``unfitted`` (columns in range without a 50 % point), ``n_side`` and ``pass``
        (every column in range fitted and within the limit, at least one column).
    """
    cols = result["cases"].get(pattern, {}).get(method)
    if cols is None:
        return None
    lo, hi = delta_range
    rows, unfitted = [], 0
    for c in cols:
        d = c.get("delta")
        if d is None or not (lo - 1e-9 <= d <= hi + 1e-9):
            continue
        r50 = c["fit"]["rho50"]
        if r50 is None:
            unfitted += 1
            rows.append({"delta": d, "rho50": None, "rho_dt": dt_rho(d), "drho": None, "status": c["fit"]["status"]})
            continue
        ref = dt_rho(d)
        rows.append({"delta": d, "rho50": r50, "rho_dt": ref, "drho": r50 - ref, "status": c["fit"]["status"]})
    dev = [r["drho"] for r in rows if r["drho"] is not None]
    worst = max((abs(x) for x in dev), default=None)
    return {"pattern": pattern, "method": method, "delta_range": list(delta_range), "limit": max_abs_drho,
            "n_side": result["config"]["n_side"], "columns": rows, "max_abs_drho": worst,
            "mean_drho": float(np.mean(dev)) if dev else None, "unfitted": unfitted,
            "pass": bool(rows) and unfitted == 0 and worst is not None and worst <= max_abs_drho}


def serving_delta(eps, columns):
    """The smallest column δ at which a map of best-k-term sparsity ``eps = k/n`` lies below the 50 % curve.

    A column serves the map when its ρ50 is at least ``eps / δ``, or when every cell of the
    column succeeded and ``eps / δ`` is within the cells that ran.

    Returns
    -------
    float or None
        None when no column does.

    Examples
    --------
    >>> cols = [{"delta": 0.1, "fit": {"rho50": 0.2, "status": "fit"}, "cells": []},
    ...         {"delta": 0.2, "fit": {"rho50": 0.25, "status": "fit"}, "cells": []}]
    >>> serving_delta(0.015, cols), serving_delta(0.045, cols), serving_delta(0.2, cols)
    (0.1, 0.2, None)
    """
    for c in sorted((c for c in columns if c.get("delta")), key=lambda c: c["delta"]):
        d, fit = c["delta"], c["fit"]
        need = eps / d
        if fit["rho50"] is not None and need <= fit["rho50"]:
            return float(d)
        if fit["status"] == "all-success":
            top = max((x["rho"] for x in c["cells"] if x["ran"]), default=0.0)
            if need <= top:
                return float(d)
    return None


def bench_phase(cfg, runner, map_paths=(), psnr_db=30.0):
    """The whole ``afmscan bench phase`` result: :func:`run_phase`, the reference, the maps, the check.

    Parameters
    ----------
    cfg : PhaseConfig
        Checked with :func:`afmscan.bench.phase_transition.check_config`.
    runner : SweepRunner
    map_paths : sequence of path
        Real height maps placed on the axes (:func:`afmscan.bench.phase_real.maps_compressibility`).
    psnr_db : float
        The maps' best-k-term PSNR target.

    Returns
    -------
    dict
        :func:`run_phase`'s keys and ``dt_curve`` (``delta``, ``rho``), ``maps`` (each with
        ``serves_from``: ``{pattern: {method: δ or None}}``), ``dt_check`` (or None),
        ``timing`` (wall time, columns computed and cached, the columns' process CPU seconds: per
        column, in total, per pattern/method, and the total over two cores, the time on two free
        cores; cached columns keep the times of the run that computed them). Non-finite numbers
        (the PSNR of an exact recovery) are None: the result is strict JSON.
    """
    if not (0.0 < psnr_db <= 120.0):
        raise InputError(f"--psnr must be in (0, 120] dB, got {psnr_db:g}")
    res = run_phase(cfg, runner)
    grid = np.linspace(0.01, 0.99, 99)
    res["dt_curve"] = {"delta": grid.tolist(), "rho": dt_curve(grid).tolist()}
    maps = maps_compressibility(list(map_paths), psnr_db)
    for mp in maps:       # the maps' ε counts DCT coefficients: only the methods scored on DCT-sparse images
        mp["serves_from"] = {p: {m: serving_delta(mp["eps"], cols) for m, cols in ms.items()
                                 if res["families"][m] == "dct"} for p, ms in res["cases"].items()}
    res["maps"] = maps
    res["maps_psnr_db"] = float(psnr_db)
    res["dt_check"] = dt_check(res)
    cols = [c for ms in res["cases"].values() for cs in ms.values() for c in cs]
    secs = [c["seconds"] for c in cols if "seconds" in c]
    cpu = [c["cpu_s"] for c in cols if "cpu_s" in c]
    per = {f"{p}/{m}": float(sum(c.get("cpu_s", 0.0) for c in cs)) for p, ms in res["cases"].items()
           for m, cs in ms.items()}
    workers = 1 if runner.scheduler == "synchronous" else getattr(runner, "n_workers", None)
    res["timing"] = {"wall_s": res.pop("wall_s"), "columns": len(cols), "computed": res["cache"].get("computed"),
                     "cached": res["cache"].get("cached"), "workers": workers,
                     "column_wall_s_mean": float(np.mean(secs)) if secs else None,
                     "column_cpu_s_mean": float(np.mean(cpu)) if cpu else None,
                     "column_cpu_s_max": float(np.max(cpu)) if cpu else None,
                     "cpu_s_total": float(np.sum(cpu)) if cpu else 0.0,
                     "cpu_s_by_case": per,
                     "two_core_estimate_s": float(np.sum(cpu)) / 2.0 if cpu else None}
    return _finite(res)        # strict JSON: a PSNR of an exact recovery is infinite, written as None


def write_phase_outputs(result, out_dir, force=False, dpi=120):
    """Write ``phase.json``, ``phase.png`` (the 50 % curves), ``phase-probability.png`` and, with maps,
    ``phase-maps.png`` (the fraction each map needs) into ``out_dir``.

    Whole or not at all (:func:`afmscan._shared.fileio.atomic_dir`); ``force`` replaces a folder
    afmscan wrote before. Returns ``{file: path}``.
    """
    out_dir = os.path.abspath(os.fspath(out_dir))
    check_output(out_dir, overwrite=force, kind="folder", name="--out", parents=True)
    with atomic_dir(out_dir, overwrite=force, parents=True) as tmp:
        write_text(os.path.join(tmp, "phase.json"),
                   json.dumps(_finite(result), indent=1, default=json_default, allow_nan=False))
        plot_phase_curves(result, os.path.join(tmp, "phase.png"), dpi=dpi)
        plot_phase_probability(result, os.path.join(tmp, "phase-probability.png"), dpi=dpi)
        if result.get("maps"):
            plot_phase_maps(result, os.path.join(tmp, "phase-maps.png"), dpi=dpi)
    return {f: os.path.join(out_dir, f) for f in PHASE_FILES if os.path.exists(os.path.join(out_dir, f))}


def _finite(x):
    """``x`` with every non-finite float as None (strict JSON)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def format_summary(result):
    """Plain text: the 50 % points per pattern and method, the Donoho–Tanner check, the maps, the time."""
    cfg = result["config"]
    lines = [f"afmscan bench phase: {cfg['n_side']}x{cfg['n_side']} px, {cfg['n_delta']} x {cfg['n_rho']} grid, "
             f"{cfg['trials']} trials, seed {cfg['seed']}; success: "
             + "; ".join(f"{f} {c}" for f, c in result["criteria"].items())]
    for p, ms in result["cases"].items():
        lines.append(f"{p}:")
        for m, cols in ms.items():
            pts = [f"{c['delta']:.2f}:{c['fit']['rho50']:.2f}" for c in cols
                   if c.get("delta") is not None and c["fit"]["rho50"] is not None]
            lines.append(f"  {m:<7} ({result['families'][m]}) rho50 at delta: " + (" ".join(pts) or "none fitted"))
    chk = result.get("dt_check")
    if chk:
        worst = "-" if chk["max_abs_drho"] is None else f"{chk['max_abs_drho']:.3f}"
        mean = "-" if chk["mean_drho"] is None else f"{chk['mean_drho']:+.3f}"
        lines.append(f"Donoho-Tanner check ({chk['pattern']} + {chk['method']}, n = {chk['n_side']}^2, delta in "
                     f"[{chk['delta_range'][0]:g}, {chk['delta_range'][1]:g}]): max |rho50 - rho_DT| {worst}, "
                     f"mean {mean}, {chk['unfitted']} unfitted column(s), limit {chk['limit']:g}: "
                     f"{'PASS' if chk['pass'] else 'MISS'}")
    if result["maps"]:
        lines.append(f"real maps (best k-term DCT approximation at {result['maps_psnr_db']:g} dB): "
                     "eps = k/n, delta_DT, smallest delta served per pattern/method")
        for mp in result["maps"]:
            serve = ", ".join(f"{p}/{m} {'-' if d is None else f'{d:.2f}'}"
                              for p, ms in mp["serves_from"].items() for m, d in ms.items())
            lines.append(f"  {mp['name']:<18} eps {mp['eps']:.4f}  delta_DT {mp['delta_dt']:.3f}  {serve}")
    t = result["timing"]
    mean = "-" if t["column_cpu_s_mean"] is None else f"{t['column_cpu_s_mean']:.1f}"
    est = "-" if t["two_core_estimate_s"] is None else f"{t['two_core_estimate_s']:.0f}"
    lines.append(f"time: {t['wall_s']:.0f} s wall, {t['computed']} column(s) computed, {t['cached']} from the cache; "
                 f"CPU {mean} s per column, {t['cpu_s_total']:.0f} s in all ({est} s on two free cores)")
    return "\n".join(lines) + "\n"
