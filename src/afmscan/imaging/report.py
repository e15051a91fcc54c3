"""The imaging report in Markdown (``report.md``, the Rerun document) and the versions it records."""

from __future__ import annotations

import os
import platform

from ..sim.scan import STATES
from importlib import metadata

__all__ = ["report_markdown", "versions", "uncertainty_lines"]


def versions():
    """Versions of afmscan and the packages that decide its results (without importing them)."""
    out = {"python": platform.python_version()}
    for name, dist in (("afmscan", "afmscan"), ("numpy", "numpy"), ("scipy", "scipy"),
                       ("rerun-sdk", "rerun-sdk")):
        try:
            out[name] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return {k: out[k] for k in ("afmscan", "python", "numpy", "scipy", "rerun-sdk")}


def _adaptive_lines(ad):
    """The rounds of an adaptive run as a Markdown table, and how its computing was charged."""
    how = ("pipelined: each round chosen while the previous one is scanned, from the data before it; "
           "only computing longer than that round is charged" if ad["pipelined"] else
           "not pipelined: the stage waits for each round's choice; every wait is charged")
    out = ["## Adaptive rounds", f"{ad['n_rounds']} rounds ({how}); intermediate estimates: {ad['estimate']}. "
           f"Computing {ad['compute_cpu_s']:.2f} s CPU in all, {ad['wait_s']:.2f} s charged as `compute`.", "",
           "| round | μ-paths | chosen from | start [s] | end [s] | compute [s] | charged [s] |", "|---|---|---|---|---|---|---|"]
    for rd in ad["rounds"]:
        src = "a priori (spread out)" if rd["a_priori"] else (("round 1" if rd["data_rounds"] == 1 else f"rounds 1–{rd['data_rounds']}") + f" ({rd['n_samples_used']} samples)")
        comp = "—" if rd["a_priori"] else f"{rd['compute_s']:.2f}"
        out.append(f"| {rd['round'] + 1} | {rd['n_targets']} | {src} | {rd['t_start_s']:.2f} | {rd['t_end_s']:.2f} | "
                   f"{comp} | {rd['wait_s']:.2f} |")
    return out + [""]


def uncertainty_lines(un):
    """The report's uncertainty section in Markdown: the std's size and its calibration, or why
    there is none (``un`` is the report's ``uncertainty``)."""
    out = ["## Uncertainty"]
    if not un.get("available"):
        return out + [un["why"], ""]
    out.append(f"Per-pixel standard deviation σ of the {un['method']} reconstruction in `{un['file']}` "
               f"(metres; also `uncertainty.png` and the `.gwy` channel \"Uncertainty (1 sigma)\"): mean "
               f"{un['mean_std_m'] * 1e9:.3g} nm, median {un['median_std_m'] * 1e9:.3g} nm, max "
               f"{un['max_std_m'] * 1e9:.3g} nm"
               + (f", Monte-Carlo error {un['mc_rel_error']:.0%} of σ" if un.get("mc_rel_error") else "") + "."
               + (f" σ is {un['sigma']}." if un.get("sigma") else ""))
    cal = un.get("calibration")
    if cal and cal.get("available", True):
        lvl = (f"; mean difference {cal['level_removed_m'] * 1e9:.3g} nm removed" if "level_removed_m" in cal
               else "")
        ok = "within" if cal["calibrated"] else "**outside**"
        out += ["", f"Calibration against the {cal['against']} ({cal['over']}, {cal['n']} of them{lvl}): "
                    f"**{cal['within_1sigma']:.3f}** within ±1σ and **{cal['within_2sigma']:.3f}** within ±2σ "
                    f"(a calibrated Gaussian: 0.683 and 0.954; target {cal['target_1sigma'][0]:.2f}–"
                    f"{cal['target_1sigma'][1]:.2f} and {cal['target_2sigma'][0]:.2f}–{cal['target_2sigma'][1]:.2f}: "
                    f"{ok} it); mean σ there {cal['mean_std_m'] * 1e9:.3g} nm against an RMS error of "
                    f"{cal['rms_error_m'] * 1e9:.3g} nm."]
    elif cal:
        out += ["", f"Calibration: not available ({cal['why']})."]
    return out + [""]


def report_markdown(report):
    """The report as Markdown (what ``report.md`` and the Rerun document show)."""
    r = report
    t = r["times_s"]
    sp = r["specimen"]
    rc = r["reconstruction"]
    lines = [
        f"# afmscan imaging run: {os.path.basename(str(sp['source']))}",
        "",
        f"Specimen {sp['shape'][0]}×{sp['shape'][1]} px over {sp['size_m'][0] * 1e6:.3g} × "
        f"{sp['size_m'][1] * 1e6:.3g} µm, height range {sp['z_range_m'] * 1e9:.1f} nm (levelled: {sp['levelled']}).",
        "",
        "## Sampling",
        f"- pattern **{r['sampling']['pattern']}**, fraction {r['sampling']['fraction']:.3f}, "
        + ("one continuous path" if r.get("path") else f"{r['sampling']['n_targets']} targets")
        + f", {r['sampling']['n_samples']} samples",
    ]
    pth = r.get("path")
    if pth:
        prm = ", ".join(f"{k} {v * 1e9:.1f} nm" if k.endswith("_m") else f"{k} {v:.4g}"
                        for k, v in pth["parameters"].items())
        lines += [f"- continuous path: {pth['length_m'] * 1e6:.1f} µm in {pth['duration_s']:.2f} s at "
                  f"{pth['speed_m_per_s'] * 1e6:.3g} µm/s (peak {pth['peak_speed_m_per_s'] * 1e6:.3g} µm/s); {prm}"]
    else:
        lines += [f"- ordering {r['sampling']['ordering']}, travel {r['sampling']['travel_m'] * 1e6:.1f} µm"]
    tr = r.get("tracking") or {}
    if tr.get("rms_m") is not None:
        mx = f", max {tr['max_m'] * 1e9:.1f} nm" if tr.get("max_m") is not None else ""
        lines += [f"- tracking error ({tr['over']}): RMS {tr['rms_m'] * 1e9:.1f} nm{mx}"]
    lines += [
        "",
        "## Time",
        "| state | seconds | share |",
        "|---|---|---|",
    ]
    for k in STATES + (("compute",) if "compute" in t else ()):
        lines.append(f"| {k} | {t[k]:.3f} | {r['time_shares'].get(k, 0):.1%} |")
    lines += [f"| **total** | **{t['total']:.3f}** | |", ""]
    ad = r.get("adaptive")
    if ad:
        lines += _adaptive_lines(ad)
    lines += [
              f"Full raster at {r['line_rate_Hz']:g} Hz: {r['raster_time_s']:.1f} s, so the sub-sampled "
              f"scan is **{r['speed_up']:.1f}× faster**.", "",
              "## Image quality (against the specimen; means removed, range of the specimen)",
              "| image | PSNR [dB] | SSIM | relative error |", "|---|---|---|---|",
              f"| reconstruction ({rc['method']}) | {rc['psnr_db']:.2f} | {rc['ssim']:.3f} | {rc['rel_error']:.3f} |"]
    if rc.get("choice"):
        ch = rc["choice"]
        lines.insert(-3, f"Reconstruction: auto chose **{ch['method']}** {ch['params']} on held-out "
                         f"{ch['holdout']['kind']} ({ch['holdout']['n_held']} samples): held-out RMS "
                         f"{ch['holdout_rms_m'] * 1e9:.3g} nm ({ch['holdout_rel']:.3f} of their spread).")
        lines.insert(-3, "")
    et = r["equal_time_raster"]
    if et:
        lines.append(f"| raster in the same time ({et['line_rate_Hz']:.2f} Hz) | {et['psnr_db']:.2f} | "
                     f"{et['ssim']:.3f} | {et['rel_error']:.3f} |")
    if r.get("uncertainty"):
        lines += [""] + uncertainty_lines(r["uncertainty"])[:-1]
    c = r["controller"]
    lines += ["", "## Controller",
              f"- {c['kind']}, N = {c['horizon']}, R = {c['gamma']:g} I, J_max = {c['J_max']}, κ(H) = {c['kappa']:.0f}, "
              f"Δu_max = {c['du_max_V']} V/sample"]
    if "constraint_active_fraction" in c:
        lines.append(f"- constraints active in {c['constraint_active_fraction']:.2%} of samples; median move "
                     f"{c['move_time_median_s'] * 1e3:.2f} ms (max {c['move_time_max_s'] * 1e3:.2f} ms); "
                     f"lost targets: {c['n_lost']}")
    v = r["versions"]
    lines += ["", f"Seed {r['seed']}; " + ", ".join(f"{k} {val}" for k, val in v.items()) + "."]
    return "\n".join(lines) + "\n"
