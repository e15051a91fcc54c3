"""``afmscan bench adaptive``: adaptive μ-paths against the fixed μ-path plan on the real maps.

Every case is a full simulated scan on the closed-loop stage (MPC, truth plant, drift, sensor
and height noise) and the library's default reconstruction of its samples, scored against the
map (PSNR, SSIM with the AFM-CS convention). Per map and fraction both plans see the same
disturbance seed; the time is the scan's simulated total, the adaptive one including the
computing charged to it (:mod:`afmscan.sim.adaptive_scan`).

* **Maps**: the real height maps of ``../shared/data/afm`` (and ``braker/``), levelled (plane,
  then median of rows) and, at the default ``--size 512``, bicubically upsampled from their
  native 256² (no map is natively 512²); each is imaged as a 5 µm field (the hardware case of
  the paper's follow-up: 512 px, 5 µm, μ-paths of 500 nm = 51 px), whatever its real size.
* **Calibration and reported sets**: the rule's defaults (``α``, the activity floor and scale,
  the first-round share, the round size) were set on :data:`CALIBRATION` only, the maps the
  reconstruction defaults were tuned on; every other map is reported.
* **Targets** (:data:`TARGETS`): at 10 %, on every map, adaptive PSNR ≥ fixed + 1 dB, SSIM ≥
  fixed, time ≤ 1.05 × fixed (issue 18); at every fraction, on every reported map, adaptive PSNR
  never below fixed by more than 0.1 dB at ≤ 1.05 × its time (issue 27: ``no_loss``). Also the gains at 5, 10 and 15 % and the **matching fraction**:
  the smallest adaptive fraction (bisection to ``match_tol``) whose PSNR reaches the fixed plan's
  at 15 %.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._shared.errors import InputError
from .recon_bench import CALIBRATION, case_seed, image_set, prepare_images
from .._shared.fileio import atomic_dir, check_output, write_text
from .._shared.jsonutil import json_default
from ..control import design_controller
from ..plan.adaptive import AdaptiveConfig
from ..plan.planner import plan_scan
from ..recon.api import DEFAULT_METHOD, reconstruct
from ..recon.metrics import image_metrics
from ..sim.adaptive_scan import simulate_adaptive_scan
from ..sim.scan import ScanTiming, simulate_scan
from ..stage.npxy100a import npxy100a
from ..stage.truth import truth_plant
from ..viz.adaptive_figure import plot_rounds
from dataclasses import asdict, replace
import json
import os

__all__ = ["bench_adaptive", "TARGETS", "CALIBRATION", "format_markdown", "write_adaptive_outputs",
           "ADAPTIVE_FILES", "DEFAULT_FRACTIONS"]

#: The issue's targets.
TARGETS = {"fraction": 0.10, "psnr_gain_db": 1.0, "time_ratio": 1.05, "match_reference": 0.15, "max_loss_db": 0.1}
#: Fractions compared when none are given.
DEFAULT_FRACTIONS = (0.05, 0.10, 0.15)
#: Files written into ``--out``.
ADAPTIVE_FILES = ("results.json", "results.md", "rounds.png")


class _Stage:
    """The controller and truth plant every case shares (designed once)."""

    def __init__(self, model=None, line_rate_Hz=1.0):
        self.model = model or npxy100a()
        self.ctrl = design_controller(self.model)
        self.truth = truth_plant(self.model)
        self.timing = ScanTiming(line_rate_Hz=line_rate_Hz)


def run_case(z, size_m, pattern, fraction, seed, stage, config=None, mupath_length_m=500e-9, keep=False):
    """One scan + reconstruction. ``pattern`` is ``mupath`` (fixed) or ``adaptive``.

    Returns
    -------
    dict
        ``psnr_db, ssim, rel_error, time_s, times_s, fraction_measured, n_targets, travel_m``,
        ``recon_method`` (the candidate the default reconstruction chose: on a map at the noise
        level the two plans can differ by that choice alone, docs/adaptive.md),
        for adaptive also ``compute_cpu_s, wait_s, overlap_margin_min_s, n_rounds``; the wall
        seconds of the simulation and of the reconstruction; with ``keep`` the arrays for the
        figure (``image``, ``samples``, ``plan``).
    """
    t0 = time.perf_counter()
    if pattern == "mupath":
        plan = plan_scan(z.shape, size_m, "mupath", fraction, seed, mupath_length_m)
        res = simulate_scan(plan, z, stage.ctrl, stage.truth, stage.timing, "mpc", seed)
    elif pattern == "adaptive":
        plan, res = simulate_adaptive_scan(z, size_m, stage.ctrl, stage.truth, stage.timing, "mpc", seed, fraction,
                                           mupath_length_m, config, keep_estimates=keep)
    else:
        raise InputError(f"pattern must be mupath or adaptive, got {pattern!r}")
    sim_wall = time.perf_counter() - t0
    s = res.samples
    t0 = time.perf_counter()
    rec = reconstruct(s["height_m"], s["row"], s["col"], z.shape, method=DEFAULT_METHOD, return_info=True)
    img = rec.image
    out = {"pattern": pattern, "fraction": float(fraction), "seed": int(seed), **image_metrics(z, img),
           "time_s": float(res.times_s["total"]), "times_s": dict(res.times_s),
           "fraction_measured": float(plan.mask.mean()), "n_targets": int(plan.n_targets),
           "travel_m": float(plan.travel_m), "n_lost": int(res.stats["n_lost"]),
           "sim_wall_s": sim_wall, "recon_wall_s": time.perf_counter() - t0, "recon_method": rec.method}
    if pattern == "adaptive":
        ad = res.stats["adaptive"]
        out.update({k: ad[k] for k in ("compute_cpu_s", "wait_s", "overlap_margin_min_s", "n_rounds")})
        out["compute_per_round_s"] = list(ad["compute_per_round_s"])
        out["activity_tests"] = "".join("-" if t is None else "P" if t["predictive"] else "f"
                                        for t in ad.get("activity_test", []))
    if keep:
        out["image"] = img
        out["samples"] = {k: np.asarray(s[k]) for k in ("row", "col", "height_m") + (("round",) if "round" in s else ())}
        out["plan"] = plan
    return out


def _reaches(value, reference):
    """``value >= reference``; for tuples ``(psnr, ssim)``, every entry."""
    if isinstance(reference, tuple):
        return all(v >= r for v, r in zip(value, reference))
    return value >= reference


def _match(evaluate, reference, known, lo=0.01, hi_max=0.30, tol=0.005):
    """Smallest fraction whose score reaches ``reference`` (bisection; the score is assumed to rise
    with the fraction). The score is a PSNR, or a tuple ``(psnr, ssim)`` that must reach every entry.

    ``known``: ``{fraction: score}`` already evaluated. Returns ``(fraction or None, evaluated)``.
    """
    pts = dict(known)
    ok = sorted(f for f, p in pts.items() if _reaches(p, reference))
    if not ok:
        f = max(pts) if pts else lo
        while f < hi_max - 1e-12:
            f = min(hi_max, round(f * 1.5, 3))
            pts[f] = evaluate(f)
            if _reaches(pts[f], reference):
                ok = [f]
                break
        if not ok:
            return None, pts
    hi = ok[0]
    below = [f for f, p in pts.items() if f < hi and not _reaches(p, reference)]
    lo = max(below) if below else lo
    while hi - lo > tol + 1e-12:
        mid = round((lo + hi) / 2, 3)
        if mid in (lo, hi):
            break
        pts[mid] = evaluate(mid)
        if _reaches(pts[mid], reference):
            hi = mid
        else:
            lo = mid
    return hi, pts


def bench_adaptive(paths, *, size=512, fractions=DEFAULT_FRACTIONS, size_m=5e-6, seed=0, config=None,
                   match_tol=0.005, ablation=False, figure_map="SBS-PMMA", maps=None, progress=None):
    """Run the benchmark (module docstring).

    Parameters
    ----------
    paths : list of path
        Height maps (:func:`afmscan.bench.recon_bench.discover_images`).
    size : int
        Grid N (native, or 2x bicubic upsampling of an N/2 map).
    fractions : sequence of float
        Fractions of both plans; must include the target's 10 % and the 15 % of the match.
    size_m : float
        Physical width of every field.
    seed : int
    config : AdaptiveConfig, optional
    match_tol : float
        Resolution of the matching-fraction bisection.
    ablation : bool
        Also at 10 %: the spread-out plan without adaptation (first round = the whole budget)
        and the non-pipelined variant.
    figure_map : str
        Keep this map's 10 % runs for the figure of the rounds.
    maps : sequence of str, optional
        Only these map names.
    progress : callable, optional
        ``progress(message)``.

    Returns
    -------
    dict
        ``rows`` (one per map), ``targets``, ``summary``, ``figure`` (arrays of the figure map),
        ``config``, ``wall_s``.
    """
    cfg = config or AdaptiveConfig()
    fr = sorted({round(float(f), 6) for f in fractions})
    for need in (TARGETS["fraction"], TARGETS["match_reference"]):
        if not any(math.isclose(f, need) for f in fr):
            raise InputError(f"--fractions must include {need:g} (the target and the match reference)")
    images, skipped = prepare_images(paths, [size])
    if maps:
        unknown = set(maps) - {im["name"] for im in images}
        if unknown:
            raise InputError(f"--maps: no such map at {size} px: {', '.join(sorted(unknown))}")
        images = [im for im in images if im["name"] in maps]
    if not images:
        raise InputError(f"no square map of {size} px (native or upsampled 2x) among the images")
    say = progress or (lambda msg: None)
    t_wall = time.perf_counter()
    stage = _Stage()
    rows, figure = [], None
    for n_im, im in enumerate(images):
        name, z = im["name"], im["z"]
        say(f"{name} ({n_im + 1}/{len(images)})")
        fixed, adapt = {}, {}
        for f in fr:
            s = case_seed(name, size, f"{f:.6f}", seed)
            keep = name == figure_map and math.isclose(f, TARGETS["fraction"])
            fixed[f] = run_case(z, size_m, "mupath", f, s, stage, keep=keep)
            adapt[f] = run_case(z, size_m, "adaptive", f, s, stage, cfg, keep=keep)
            say(f"  {f:.0%}: fixed {fixed[f]['psnr_db']:.2f} dB, adaptive {adapt[f]['psnr_db']:.2f} dB, "
                f"time x{adapt[f]['time_s'] / fixed[f]['time_s']:.3f}")
            if keep:
                figure = {"name": name, "z": z, "fixed": fixed[f], "adaptive": adapt[f]}
        ref_f = min(fr, key=lambda f: abs(f - TARGETS["match_reference"]))
        ref = fixed[ref_f]
        extra = {}

        def evaluate(f, name=name, z=z, extra=extra):
            if f not in extra:
                extra[f] = run_case(z, size_m, "adaptive", f, case_seed(name, size, f"{f:.6f}", seed), stage, cfg)
                say(f"  match: adaptive {f:.1%} -> {extra[f]['psnr_db']:.2f} dB, SSIM {extra[f]['ssim']:.3f} "
                    f"(fixed {ref_f:.0%}: {ref['psnr_db']:.2f} dB, {ref['ssim']:.3f})")
            return extra[f]["psnr_db"], extra[f]["ssim"]

        def match(both):
            known = {f: (adapt[f]["psnr_db"], adapt[f]["ssim"]) for f in fr}
            known.update({f: (r["psnr_db"], r["ssim"]) for f, r in extra.items()})
            if both:
                f_m, pts = _match(evaluate, (ref["psnr_db"], ref["ssim"]), known, tol=match_tol)
            else:
                f_m, pts = _match(lambda f: evaluate(f)[0], ref["psnr_db"], {f: v[0] for f, v in known.items()},
                                  tol=match_tol)
            at = adapt.get(f_m) or extra.get(f_m)
            return {"fraction": f_m, "psnr_db": None if at is None else at["psnr_db"],
                    "ssim": None if at is None else at["ssim"], "time_s": None if at is None else at["time_s"]}

        m_psnr = match(False)
        m_both = match(True)
        row = {"image": name, "set": image_set(name), "size": size, "upsampled": im["upsampled"],
               "fixed": {f"{f:g}": _strip(r) for f, r in fixed.items()},
               "adaptive": {f"{f:g}": _strip(r) for f, r in adapt.items()},
               "match": {"reference_fraction": ref_f, "reference_psnr_db": ref["psnr_db"],
                         "reference_ssim": ref["ssim"], "reference_time_s": ref["time_s"], **m_psnr,
                         "psnr_and_ssim": m_both,
                         "evaluated": {f"{f:g}": [r["psnr_db"], r["ssim"]] for f, r in
                                       sorted({**adapt, **extra}.items())}}}
        if ablation:
            f10 = min(fr, key=lambda f: abs(f - TARGETS["fraction"]))
            s = case_seed(name, size, f"{f10:.6f}", seed)
            row["ablation"] = {
                "spread_only": _strip(run_case(z, size_m, "adaptive", f10, s, stage, replace(cfg, first_round=1.0))),
                "not_pipelined": _strip(run_case(z, size_m, "adaptive", f10, s, stage, replace(cfg, pipelined=False)))}
            say(f"  ablation at {f10:.0%}: spread only {row['ablation']['spread_only']['psnr_db']:.2f} dB, "
                f"not pipelined {row['ablation']['not_pipelined']['psnr_db']:.2f} dB")
        rows.append(row)
    result = {"rows": rows, "skipped": skipped, "targets": dict(TARGETS), "fractions": fr, "size": size,
              "size_m": size_m, "seed": seed, "config": asdict(cfg), "calibration": list(CALIBRATION),
              "wall_s": time.perf_counter() - t_wall}
    result["summary"] = evaluate_targets(result)
    result["figure"] = figure
    return result


def _strip(r):
    return {k: v for k, v in r.items() if k not in ("image", "samples", "plan")}


def _key(f):
    return f"{f:g}"


def evaluate_targets(result):
    """Per map and per set: PASS/MISS of the 10 % target, the gains, the matching fractions."""
    t = result["targets"]
    k10 = _key(min(result["fractions"], key=lambda f: abs(f - t["fraction"])))
    per_map = {}
    for r in result["rows"]:
        a, f = r["adaptive"][k10], r["fixed"][k10]
        gain = a["psnr_db"] - f["psnr_db"]
        ratio = a["time_s"] / f["time_s"]
        per_map[r["image"]] = {"set": r["set"], "psnr_gain_db": gain, "ssim_gain": a["ssim"] - f["ssim"],
                               "time_ratio": ratio,
                               "pass": bool(gain >= t["psnr_gain_db"] and a["ssim"] >= f["ssim"]
                                            and ratio <= t["time_ratio"]),
                               **_no_loss(r, result["fractions"], t)}
    out = {"per_map": per_map}
    for st in ("calibration", "reported"):
        ms = [m for m in per_map.values() if m["set"] == st]
        if ms:
            fm = [r["match"]["fraction"] for r in result["rows"] if r["set"] == st]
            fb = [r["match"]["psnr_and_ssim"]["fraction"] for r in result["rows"] if r["set"] == st]
            out[st] = {"n": len(ms), "all_pass": all(m["pass"] for m in ms),
                       "min_gain_db": min(m["psnr_gain_db"] for m in ms),
                       "max_time_ratio": max(m["time_ratio"] for m in ms),
                       "max_match_fraction": None if None in fm else max(fm),
                       "max_match_fraction_psnr_and_ssim": None if None in fb else max(fb)}
    out["all_pass"] = all(m["pass"] for m in per_map.values())
    rep = [m for m in per_map.values() if m["set"] == "reported"]
    out["no_loss_reported"] = bool(rep) and all(m["no_loss"] for m in rep)
    return out


def _no_loss(row, fractions, t):
    """Issue 27: at every fraction, adaptive PSNR >= fixed - max_loss_db at <= time_ratio x its time."""
    gains = [row["adaptive"][_key(f)]["psnr_db"] - row["fixed"][_key(f)]["psnr_db"] for f in fractions]
    ratios = [row["adaptive"][_key(f)]["time_s"] / row["fixed"][_key(f)]["time_s"] for f in fractions]
    return {"min_gain_all_fractions_db": min(gains), "max_time_ratio_all_fractions": max(ratios),
            "no_loss": bool(min(gains) >= -t["max_loss_db"] and max(ratios) <= t["time_ratio"])}


def _f(v, fmt):
    return "—" if v is None else format(v, fmt)


def format_markdown(result):
    """The benchmark's tables as Markdown."""
    t = result["targets"]
    fr = result["fractions"]
    k10 = _key(min(fr, key=lambda f: abs(f - t["fraction"])))
    rows = sorted(result["rows"], key=lambda r: (r["set"] != "calibration", r["image"]))
    lines = [f"# afmscan bench adaptive: {len(rows)} maps at {result['size']}² over "
             f"{result['size_m'] * 1e6:g} µm, seed {result['seed']}", "",
             f"Calibration set (the rule's defaults were set on these): {', '.join(result['calibration'])}; "
             "every other map is reported. Time: simulated scan total (adaptive: with the computing charged).", "",
             f"## Target at {float(k10):.0%}: PSNR ≥ fixed + {t['psnr_gain_db']:g} dB, SSIM ≥ fixed, "
             f"time ≤ {t['time_ratio']:g} × fixed", "",
             "| map | set | fixed PSNR | adaptive PSNR | gain [dB] | fixed SSIM | adaptive SSIM | fixed time [s] | "
             "adaptive time [s] | ratio | compute CPU [s] | charged [s] | result |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    per = result["summary"]["per_map"]
    for r in rows:
        a, f = r["adaptive"][k10], r["fixed"][k10]
        m = per[r["image"]]
        lines.append(f"| {r['image']} | {r['set']} | {f['psnr_db']:.2f} | {a['psnr_db']:.2f} | {m['psnr_gain_db']:+.2f} | "
                     f"{f['ssim']:.3f} | {a['ssim']:.3f} | {f['time_s']:.2f} | {a['time_s']:.2f} | "
                     f"{m['time_ratio']:.3f} | {a['compute_cpu_s']:.2f} | {a['wait_s']:.2f} | "
                     f"{'PASS' if m['pass'] else 'MISS'} |")
    lines += ["", "## Gain over the fixed μ-path plan at each fraction", "",
              "| map | set | " + " | ".join(f"ΔPSNR {f:.0%} [dB]" for f in fr) + " | "
              + " | ".join(f"ΔSSIM {f:.0%}" for f in fr) + " | " + " | ".join(f"time ratio {f:.0%}" for f in fr) + " |",
              "|---|---|" + "---:|" * (3 * len(fr))]
    for r in rows:
        a, f = r["adaptive"], r["fixed"]
        lines.append(f"| {r['image']} | {r['set']} | "
                     + " | ".join(f"{a[_key(x)]['psnr_db'] - f[_key(x)]['psnr_db']:+.2f}" for x in fr) + " | "
                     + " | ".join(f"{a[_key(x)]['ssim'] - f[_key(x)]['ssim']:+.3f}" for x in fr) + " | "
                     + " | ".join(f"{a[_key(x)]['time_s'] / f[_key(x)]['time_s']:.3f}" for x in fr) + " |")
    lines += ["", f"## Matching fraction: adaptive PSNR ≥ fixed μ-paths at {t['match_reference']:.0%}", "",
              "PSNR only: the smallest adaptive fraction whose PSNR reaches the fixed plan's at 15 % (bisection to "
              "0.5 %); PSNR and SSIM: whose PSNR and SSIM both reach it.", "",
              "| map | set | fixed 15 % PSNR / SSIM | fraction (PSNR only) | its PSNR / SSIM | samples saved | "
              "time vs fixed 15 % | fraction (PSNR and SSIM) | samples saved | time vs fixed 15 % |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        mt = r["match"]
        fm, bo = mt["fraction"], mt["psnr_and_ssim"]
        fb = bo["fraction"]

        def saved(f, t):
            return ("—", "—") if f is None else (format(1 - f / mt["reference_fraction"], ".0%"),
                                                 format(t / mt["reference_time_s"], ".3f"))
        s1, t1 = saved(fm, mt["time_s"])
        s2, t2 = saved(fb, bo["time_s"])
        lines.append(f"| {r['image']} | {r['set']} | {mt['reference_psnr_db']:.2f} / {mt['reference_ssim']:.3f} | "
                     f"{_f(fm, '.1%')} | {_f(mt['psnr_db'], '.2f')} / {_f(mt['ssim'], '.3f')} | {s1} | {t1} | "
                     f"{_f(fb, '.1%')} | {s2} | {t2} |")
    if any("ablation" in r for r in rows):
        lines += ["", f"## Ablation at {float(k10):.0%}: where the gain comes from", "",
                  "| map | set | fixed (random μ-paths) | spread only (no data used) | adaptive, pipelined | "
                  "adaptive, not pipelined | not pipelined: time ratio |", "|---|---|---:|---:|---:|---:|---:|"]
        for r in rows:
            if "ablation" not in r:
                continue
            ab = r["ablation"]
            lines.append(f"| {r['image']} | {r['set']} | {r['fixed'][k10]['psnr_db']:.2f} | "
                         f"{ab['spread_only']['psnr_db']:.2f} | {r['adaptive'][k10]['psnr_db']:.2f} | "
                         f"{ab['not_pipelined']['psnr_db']:.2f} | "
                         f"{ab['not_pipelined']['time_s'] / r['fixed'][k10]['time_s']:.3f} |")
    s = result["summary"]
    lines += ["", "## Summary", ""]
    for st in ("calibration", "reported"):
        if st in s:
            x = s[st]
            lines.append(f"- {st} ({x['n']} maps): {'all PASS' if x['all_pass'] else 'not all PASS'}; smallest gain "
                         f"{x['min_gain_db']:+.2f} dB, largest time ratio {x['max_time_ratio']:.3f}; "
                         f"largest matching fraction {_f(x['max_match_fraction'], '.1%')} (PSNR only), "
                         f"{_f(x['max_match_fraction_psnr_and_ssim'], '.1%')} (PSNR and SSIM)")
    lines.append(f"- never below fixed by more than {t['max_loss_db']:g} dB at ≤ {t['time_ratio']:g} × its time, "
                 f"every fraction, every reported map: {'PASS' if s['no_loss_reported'] else 'MISS'} (smallest gain "
                 + ", ".join(f"{k} {m['min_gain_all_fractions_db']:+.2f} dB" for k, m in s["per_map"].items()
                             if m["set"] == "reported") + ")")
    lines.append(f"- wall time {result['wall_s']:.0f} s")
    return "\n".join(lines) + "\n"


def write_adaptive_outputs(result, out_dir, force=False, figure_dpi=110, figure_colours=None):
    """Write ``results.json``, ``results.md`` and the figure of the rounds into ``out_dir``, whole or not at all
    (``figure_dpi``, ``figure_colours``: :func:`afmscan.viz.adaptive_figure.plot_rounds`)."""
    out_dir = os.path.abspath(os.fspath(out_dir))
    check_output(out_dir, overwrite=force, kind="folder", name="--out", parents=True)
    with atomic_dir(out_dir, overwrite=force, parents=True) as tmp:
        data = {k: v for k, v in result.items() if k != "figure"}
        write_text(os.path.join(tmp, "results.json"), json.dumps(data, indent=2, default=json_default, allow_nan=False))
        write_text(os.path.join(tmp, "results.md"), format_markdown(result))
        if result.get("figure") is not None:
            figure_from_result(result["figure"], os.path.join(tmp, "rounds.png"), dpi=figure_dpi,
                               colours=figure_colours)
    return {f: os.path.join(out_dir, f) for f in ADAPTIVE_FILES if os.path.exists(os.path.join(out_dir, f))}


def figure_from_result(fig, path, overwrite=False, dpi=110, colours=None):
    """The figure of the rounds (:func:`afmscan.viz.adaptive_figure.plot_rounds`) from a kept 10 % case."""
    a, f = fig["adaptive"], fig["fixed"]
    plan = a["plan"]
    return plot_rounds(path, fig["z"], plan.segments, plan.rounds["round_of_target"], plan.rounds["records"],
                       plan.rounds["estimates"], a["image"], f["image"], f["plan"].segments,
                       {"adaptive": (a["psnr_db"], a["ssim"], a["time_s"]),
                        "fixed": (f["psnr_db"], f["ssim"], f["time_s"])},
                       title=f"{fig['name']}: adaptive μ-paths at {a['fraction']:.0%}", overwrite=overwrite,
                       dpi=dpi, colours=colours)
