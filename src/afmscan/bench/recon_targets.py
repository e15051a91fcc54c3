"""The reconstruction benchmark's evaluators: the speed/quality targets (:data:`TARGETS`) and the
per-set targets against biharmonic on the same samples (:data:`TARGETS_14`), and the summary text."""

from __future__ import annotations

import math

import numpy as np

from ..recon.api import BASELINES
from .recon_images import image_set


#: The issue's targets (figures used by :func:`evaluate_targets`).
TARGETS = {
    "random_fraction": 0.15,          # target 1: random 15 %
    "random_time_ratio": 1.0 / 3.0,   # ... in <= 1/3 of biharmonic's time, PSNR >= its
    "mupath_fractions": (0.10, 0.15),  # target 2: μ-paths at 10-15 %
    "mupath_gain_db": 3.0,            # ... >= 3 dB better than biharmonic
    "time_size": 512,                 # target 3: a 512² reconstruction
    "time_limit_s": 2.0,              # ... in <= 2 s on one core
}

#: Issue 14's targets, per image set (calibration / reported), against biharmonic per case.
TARGETS_14 = {
    "psnr_margin_db": 0.1,      # N1: PSNR >= biharmonic - 0.1 dB in every case ...
    "ssim_margin": 0.005,       # ... and SSIM >= biharmonic - 0.005
    "mean_gain_db": 2.0,        # N2: mean PSNR gain >= +2 dB
    "auto_size": 512,           # N3: a 512² auto reconstruction ...
    "auto_time_s": 1.0,         # ... in <= 1 s (median over cases)
    "auto_time_ratio": 1 / 3,   # ... and <= 1/3 of biharmonic's time (median of case ratios)
    "one_time_s": 0.3,          # N4: one 512² reconstruction <= 0.3 s (median)
}

REFERENCE = "biharmonic"

def _median(xs):
    xs = [x for x in xs if x is not None and np.isfinite(x)]
    return float(np.median(xs)) if xs else float("nan")


def _sel(rows, **kw):
    out = []
    for r in rows:
        ok = True
        for k, v in kw.items():
            if k == "fraction":
                ok = ok and math.isclose(r["fraction"], v, abs_tol=1e-9)
            else:
                ok = ok and r[k] == v
        if ok:
            out.append(r)
    return out


def evaluate_targets(rows, methods):
    """Check the issue's targets on benchmark rows.

    * T1, per size: at random 15 %, a method's median PSNR over images is at least
      biharmonic's and its median time ratio ``t / t_biharmonic`` (paired per image) is at
      most 1/3.
    * T2, per size: on μ-paths at each of 10 % and 15 % (those run), a method's median
      PSNR over images is at least 3 dB above biharmonic's.
    * T3: at size 512, a method's median wall time (all cases, one core) is at most 2 s.

    Returns
    -------
    dict
        ``targets``: a list of per-target dicts with per-method figures and ``status``
        ("PASS", "MISS" or "not run"), and ``medians``: median PSNR, SSIM, relative error
        and time per size x pattern x fraction x method.
    """
    cs = [m for m in methods if m not in BASELINES]
    sizes = sorted({r["size"] for r in rows})
    targets = []
    # T1
    f1 = TARGETS["random_fraction"]
    for s in sizes:
        ref = _sel(rows, size=s, pattern="random", fraction=f1, method=REFERENCE)
        t = {"id": "T1", "size": s,
             "statement": f"random {f1:.0%}: median PSNR >= biharmonic's in <= 1/3 of its time",
             "reference": None, "methods": {}, "status": "not run"}
        if ref:
            ref_psnr = _median([r["psnr_db"] for r in ref])
            ref_t = {r["image"]: r["time_s"] for r in ref}
            t["reference"] = {"psnr_db": ref_psnr, "time_s": _median(list(ref_t.values()))}
            for m in cs:
                mr = _sel(rows, size=s, pattern="random", fraction=f1, method=m)
                if not mr:
                    continue
                psnr = _median([r["psnr_db"] for r in mr])
                ratio = _median([r["time_s"] / ref_t[r["image"]] for r in mr if r["image"] in ref_t])
                ok = psnr >= ref_psnr and ratio <= TARGETS["random_time_ratio"]
                t["methods"][m] = {"psnr_db": psnr, "delta_db": psnr - ref_psnr,
                                   "time_s": _median([r["time_s"] for r in mr]),
                                   "time_ratio": ratio, "status": "PASS" if ok else "MISS"}
            t["status"] = _overall(t["methods"])
        targets.append(t)
    # T2
    fr2 = TARGETS["mupath_fractions"]
    for s in sizes:
        t = {"id": "T2", "size": s,
             "statement": f"mu-paths {fr2[0]:.0%}-{fr2[-1]:.0%}: median PSNR >= biharmonic's "
                          f"+ {TARGETS['mupath_gain_db']:g} dB",
             "reference": {}, "methods": {}, "status": "not run"}
        fracs = [f for f in fr2 if _sel(rows, size=s, pattern="mupath", fraction=f, method=REFERENCE)]
        if fracs:
            t["mupath_px"] = _sel(rows, size=s, pattern="mupath")[0]["mupath_px"]
            for f in fracs:
                t["reference"][f"{f:g}"] = _median(
                    [r["psnr_db"] for r in _sel(rows, size=s, pattern="mupath", fraction=f,
                                                method=REFERENCE)])
            for m in cs:
                deltas = {}
                for f in fracs:
                    mr = _sel(rows, size=s, pattern="mupath", fraction=f, method=m)
                    if mr:
                        deltas[f"{f:g}"] = _median([r["psnr_db"] for r in mr]) - t["reference"][f"{f:g}"]
                if deltas:
                    ok = min(deltas.values()) >= TARGETS["mupath_gain_db"]
                    t["methods"][m] = {"delta_db": deltas, "status": "PASS" if ok else "MISS"}
            t["status"] = _overall(t["methods"])
        targets.append(t)
    # T3
    s3 = TARGETS["time_size"]
    t = {"id": "T3", "size": s3,
         "statement": f"a {s3}x{s3} reconstruction in <= {TARGETS['time_limit_s']:g} s on one core "
                      f"(median over all cases)",
         "reference": None, "methods": {}, "status": "not run"}
    if s3 in sizes:
        for m in methods:
            mr = _sel(rows, size=s3, method=m)
            if mr:
                tm = _median([r["time_s"] for r in mr])
                t["methods"][m] = {"time_s": tm, "max_time_s": float(max(r["time_s"] for r in mr)),
                                   "status": "PASS" if tm <= TARGETS["time_limit_s"] else "MISS"}
        t["status"] = _overall({k: v for k, v in t["methods"].items() if k in cs})
    targets.append(t)
    medians = []
    keys = sorted({(r["size"], r["pattern"], r["fraction"]) for r in rows})
    for s, p, f in keys:
        for m in methods:
            mr = _sel(rows, size=s, pattern=p, fraction=f, method=m)
            if mr:
                medians.append({"size": s, "pattern": p, "fraction": f, "method": m,
                                "n_images": len(mr),
                                "psnr_db": _median([r["psnr_db"] for r in mr]),
                                "ssim": _median([r["ssim"] for r in mr]),
                                "rel_error": _median([r["rel_error"] for r in mr]),
                                "time_s": _median([r["time_s"] for r in mr])})
    targets.extend(evaluate_issue14(rows, methods))
    return {"targets": targets, "medians": medians}


def paired_cases(rows, method):
    """Each case of ``method`` with biharmonic's figures on the same samples.

    Returns
    -------
    list of dict
        ``image, set, size, upsampled, pattern, fraction, psnr_db, ssim, time_s``, the
        biharmonic ``ref_psnr_db, ref_ssim, ref_time_s``, and ``d_psnr_db``, ``d_ssim``,
        ``time_ratio``; ``choice`` for ``auto``.
    """
    key = lambda r: (r["image"], r["size"], r["pattern"], round(r["fraction"], 9))
    ref = {key(r): r for r in rows if r["method"] == REFERENCE}
    out = []
    for r in rows:
        if r["method"] != method or key(r) not in ref:
            continue
        b = ref[key(r)]
        out.append({"image": r["image"], "set": r.get("set", image_set(r["image"])),
                    "size": r["size"], "upsampled": r["upsampled"], "pattern": r["pattern"],
                    "fraction": r["fraction"], "psnr_db": r["psnr_db"], "ssim": r["ssim"],
                    "time_s": r["time_s"], "ref_psnr_db": b["psnr_db"], "ref_ssim": b["ssim"],
                    "ref_time_s": b["time_s"], "d_psnr_db": r["psnr_db"] - b["psnr_db"],
                    "d_ssim": r["ssim"] - b["ssim"], "time_ratio": r["time_s"] / b["time_s"],
                    "cpu_s": r.get("cpu_s"), "cpu_ratio": (r["cpu_s"] / b["cpu_s"]
                                                           if r.get("cpu_s") and b.get("cpu_s") else None),
                    "choice": r.get("choice")})
    return out


def evaluate_issue14(rows, methods):
    """Issue 14's targets per image set, for every non-baseline method.

    * N1: in every case PSNR >= biharmonic - 0.1 dB and SSIM >= biharmonic - 0.005;
    * N2: mean PSNR gain over biharmonic >= +2 dB;
    * N3: ``auto`` at 512²: median time <= 1 s and median time ratio <= 1/3;
    * N4: one 512² reconstruction (each method): median time <= 0.3 s.

    Returns
    -------
    list of dict
        ``id``, ``set``, ``statement``, ``methods`` (``{name: {"text", "status", ...}}``),
        ``status`` (PASS when ``auto`` passes, or, without ``auto``, any method).
    """
    T = TARGETS_14
    cs = [m for m in methods if m not in BASELINES]
    out = []
    for st in ("calibration", "reported"):
        sub = [r for r in rows if r.get("set", image_set(r["image"])) == st]
        if not sub:
            continue
        n1 = {"id": "N1", "set": st, "methods": {},
              "statement": f"every case: PSNR >= biharmonic - {T['psnr_margin_db']:g} dB and "
                           f"SSIM >= biharmonic - {T['ssim_margin']:g}"}
        n2 = {"id": "N2", "set": st, "methods": {},
              "statement": f"mean PSNR gain over biharmonic >= +{T['mean_gain_db']:g} dB"}
        n4 = {"id": "N4", "set": st, "methods": {},
              "statement": f"one {T['auto_size']}² reconstruction <= {T['one_time_s']:g} s (median)"}
        for m in cs:
            pc = paired_cases(sub, m)
            if not pc:
                continue
            bad = [p for p in pc if p["d_psnr_db"] < -T["psnr_margin_db"]
                   or p["d_ssim"] < -T["ssim_margin"]]
            worst_p = min(p["d_psnr_db"] for p in pc)
            worst_s = min(p["d_ssim"] for p in pc)
            n1["methods"][m] = {"n_cases": len(pc), "n_fail": len(bad),
                                "worst_d_psnr_db": worst_p, "worst_d_ssim": worst_s,
                                "fails": [f"{p['image']} {p['size']} {p['pattern']} "
                                          f"{p['fraction']:g}" for p in bad],
                                "status": "PASS" if not bad else "MISS",
                                "text": f"{len(pc) - len(bad)}/{len(pc)} cases pass; worst "
                                        f"{worst_p:+.2f} dB, SSIM {worst_s:+.4f}"}
            gain = float(np.mean([p["d_psnr_db"] for p in pc]))
            n2["methods"][m] = {"mean_gain_db": gain, "status": "PASS" if gain >= T["mean_gain_db"]
                                else "MISS", "text": f"mean {gain:+.2f} dB over {len(pc)} cases"}
            big = [p for p in pc if p["size"] == T["auto_size"]]
            if big:
                tm = _median([p["time_s"] for p in big])
                n4["methods"][m] = {"time_s": tm, "status": "PASS" if tm <= T["one_time_s"] else "MISS",
                                    "text": f"median {tm:.3f} s, max "
                                            f"{max(p['time_s'] for p in big):.3f} s"}
        n3 = {"id": "N3", "set": st, "methods": {},
              "statement": f"auto at {T['auto_size']}²: median <= {T['auto_time_s']:g} s and <= 1/3 "
                           f"of biharmonic's time"}
        big = [p for p in paired_cases(sub, "auto") if p["size"] == T["auto_size"]]
        if big:
            tm = _median([p["time_s"] for p in big])
            ratio = _median([p["time_ratio"] for p in big])
            ok = tm <= T["auto_time_s"] and ratio <= T["auto_time_ratio"]
            n3["methods"]["auto"] = {"time_s": tm, "time_ratio": ratio, "status": "PASS" if ok else "MISS",
                                     "text": f"median {tm:.3f} s (max {max(p['time_s'] for p in big):.3f} s)"
                                             f", {ratio:.3f} x biharmonic (max "
                                             f"{max(p['time_ratio'] for p in big):.3f})"}
        for t in (n1, n2, n3, n4):
            ms = t["methods"]
            if not ms:
                t["status"] = "not run"
            elif "auto" in ms:
                t["status"] = ms["auto"]["status"]
            else:
                t["status"] = _overall(ms)
            out.append(t)
    return out


def _overall(per_method):
    """PASS when at least one compressed-sensing method passes (the best one is named)."""
    if not per_method:
        return "not run"
    return "PASS" if any(v["status"] == "PASS" for v in per_method.values()) else "MISS"


def format_summary(result):
    """Plain-text summary: each target, the measured figures per method, PASS/MISS."""
    cfg, env, summ = result["config"], result["environment"], result["summary"]
    names = sorted({r["image"] for r in result["rows"]})
    ups = sorted({r["size"] for r in result["rows"] if r["upsampled"]})
    lines = [f"afmscan bench recon: {len(names)} images ({', '.join(names)}), sizes "
             f"{', '.join(str(s) for s in sorted({r['size'] for r in result['rows']}))}"
             + (f" ({', '.join(map(str, ups))} upsampled 2x)" if ups else "")
             + f"; {env['n_cases']} cases in {env['elapsed_s']:.0f} s on {cfg['workers']} worker(s)"]
    for s in result["skipped"]:
        lines.append(f"  skipped {s['name']} at {s['size']}: {s['reason']}")
    for t in summ["targets"]:
        head = f"{t['id']} [{t['status']}] {t['statement']}"
        if t["id"].startswith("N"):
            lines.append(head + f" - {t['set']} set")
            for m, v in t["methods"].items():
                lines.append(f"    {m:<10} {v['text']}  {v['status']}")
            continue
        if t["id"] != "T3":
            head += f" - size {t['size']}"
            if t.get("mupath_px"):
                head += f", mu-path {t['mupath_px']} px"
        lines.append(head)
        if t["status"] == "not run":
            lines.append("    not run (case not in this benchmark)")
            continue
        if t["id"] == "T1":
            ref = t["reference"]
            lines.append(f"    biharmonic: {ref['psnr_db']:.2f} dB, {ref['time_s']:.3f} s")
            for m, v in t["methods"].items():
                lines.append(f"    {m:<10} {v['psnr_db']:6.2f} dB ({v['delta_db']:+.2f} dB), "
                             f"{v['time_s']:.3f} s = {v['time_ratio']:.2f} x biharmonic  {v['status']}")
        elif t["id"] == "T2":
            ref = ", ".join(f"{float(k):.0%}: {v:.2f} dB" for k, v in t["reference"].items())
            lines.append(f"    biharmonic: {ref}")
            for m, v in t["methods"].items():
                d = ", ".join(f"{d:+.2f} dB at {float(k):.0%}" for k, d in v["delta_db"].items())
                lines.append(f"    {m:<10} {d}  {v['status']}")
        else:
            for m, v in t["methods"].items():
                tag = v["status"] if m not in BASELINES else "(baseline)"
                lines.append(f"    {m:<10} median {v['time_s']:.3f} s, max {v['max_time_s']:.3f} s  {tag}")
    return "\n".join(lines)
