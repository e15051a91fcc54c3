"""The reconstruction benchmark's outputs: CSV, JSON, Markdown and the figures, written whole or
not at all."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..recon.api import BASELINES
from .._shared.fileio import atomic_dir, write_text
from ..viz.save import save_figure
from .recon_figures import examples_figure, quality_figure
from .recon_targets import format_summary, paired_cases


def _markdown(result):
    summ = result["summary"]
    out = ["# Reconstruction benchmark", "", "```", format_summary(result), "```", "",
           "## Medians over images", "",
           "| size | pattern | fraction | method | images | PSNR (dB) | SSIM | rel. error | time (s) |",
           "|---:|---|---:|---|---:|---:|---:|---:|---:|"]
    for m in summ["medians"]:
        out.append(f"| {m['size']} | {m['pattern']} | {m['fraction']:g} | {m['method']} | "
                   f"{m['n_images']} | {m['psnr_db']:.2f} | {m['ssim']:.3f} | "
                   f"{m['rel_error']:.3f} | {m['time_s']:.3f} |")
    methods = result["config"]["methods"]
    for m in [m for m in methods if m not in BASELINES]:
        pc = paired_cases(result["rows"], m)
        if not pc:
            continue
        out += ["", f"## {m} against biharmonic, per case", "",
                "| set | image | size | pattern | fraction | PSNR (dB) | Δ PSNR | SSIM | Δ SSIM | "
                "time (s) | × biharmonic | choice |",
                "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---|"]
        for p in sorted(pc, key=lambda p: (p["set"], p["image"], p["size"], p["pattern"], p["fraction"])):
            out.append(f"| {p['set']} | {p['image']} | {p['size']}{' (up)' if p['upsampled'] else ''} | "
                       f"{p['pattern']} | {p['fraction']:g} | {p['psnr_db']:.2f} | {p['d_psnr_db']:+.2f} | "
                       f"{p['ssim']:.3f} | {p['d_ssim']:+.4f} | {p['time_s']:.3f} | {p['time_ratio']:.3f} | "
                       f"{p['choice'] or ''} |")
        for st in ("calibration", "reported"):
            q = [p for p in pc if p["set"] == st]
            if q:
                out.append(f"| **{st} mean** | {len(q)} cases | | | | "
                           f"{np.mean([p['psnr_db'] for p in q]):.2f} | "
                           f"{np.mean([p['d_psnr_db'] for p in q]):+.2f} | "
                           f"{np.mean([p['ssim'] for p in q]):.3f} | "
                           f"{np.mean([p['d_ssim'] for p in q]):+.4f} | "
                           f"{np.mean([p['time_s'] for p in q]):.3f} | "
                           f"{np.median([p['time_ratio'] for p in q]):.3f} (median) | |")
    out += ["", "## All cases", "",
            "| image | size | pattern | fraction | method | PSNR (dB) | SSIM | rel. error | time (s) |",
            "|---|---:|---|---:|---|---:|---:|---:|---:|"]
    for r in result["rows"]:
        out.append(f"| {r['image']}{' (up)' if r['upsampled'] else ''} | {r['size']} | "
                   f"{r['pattern']} | {r['fraction']:g} | {r['method']} | {r['psnr_db']:.2f} | "
                   f"{r['ssim']:.3f} | {r['rel_error']:.3f} | {r['time_s']:.3f} |")
    return "\n".join(out) + "\n"


_CSV_COLS = ("image", "set", "size", "upsampled", "pattern", "fraction", "fraction_actual",
             "mupath_px", "method", "psnr_db", "ssim", "rel_error", "time_s", "cpu_s", "seed", "choice",
             "holdout_rms_m")


def _csv(rows):
    lines = [",".join(_CSV_COLS)]
    for r in rows:
        vals = []
        for c in _CSV_COLS:
            v = r.get(c)
            vals.append("" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)))
        lines.append(",".join(vals))
    return "\n".join(lines) + "\n"


def result_to_json(result):
    """The benchmark result as plain JSON-able data (no example images; NaN -> null)."""
    def clean(o):
        if isinstance(o, dict):
            return {str(k): clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, (np.floating, float)):
            return None if not np.isfinite(o) else float(o)
        if isinstance(o, np.integer):
            return int(o)
        if isinstance(o, np.bool_):
            return bool(o)
        return o
    return clean({k: v for k, v in result.items() if k != "examples"})


def write_outputs(result, out_dir, *, overwrite=False):
    """Write ``results.csv``, ``results.json``, ``results.md`` and the two figures into ``out_dir``,
    whole or not at all (:func:`afmscan._shared.fileio.atomic_dir`; missing parents are made).

    Returns
    -------
    list of pathlib.Path
    """
    out = Path(out_dir)
    text = {"results.csv": _csv(result["rows"]),
            "results.json": json.dumps(result_to_json(result), indent=1, allow_nan=False) + "\n",
            "results.md": _markdown(result)}
    figs = {"quality_vs_fraction.png": quality_figure(result),
            "examples.png": examples_figure(result)}
    names = list(text) + [n for n, fig in figs.items() if fig is not None]
    with atomic_dir(out, overwrite=overwrite, parents=True) as tmp:
        for n, t in text.items():
            write_text(Path(tmp) / n, t)
        for n, fig in figs.items():
            if fig is not None:
                save_figure(fig, Path(tmp) / n, dpi=100)
    return [out / n for n in names]
