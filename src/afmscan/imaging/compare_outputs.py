"""The files of ``afmscan compare``: the table as CSV, JSON and Markdown, and its two figures,
written into one folder whole or not at all (:func:`write_compare_outputs`); the rows come from
:func:`afmscan.imaging.compare.compare_patterns`."""

from __future__ import annotations

import csv
import io
import json
import os

from .._shared.fileio import atomic_dir, check_output, write_text
from .._shared.jsonutil import json_default
from ..viz.compare_figure import plot_compare, plot_examples
from .compare import TABLE_COLUMNS, CompareResult
from .job import CONFIG_COPY, default_out_dir

__all__ = ["COMPARE_FILES", "compare_markdown", "compare_csv", "compare_json", "default_compare_dir",
           "check_compare_outputs", "write_compare_outputs"]

#: The files ``afmscan compare`` writes (and ``config.toml`` with ``--config``).
COMPARE_FILES = ("compare.csv", "compare.json", "compare.md", "compare.png", "examples.png")


def _fmt(v, k):
    if v is None:
        return ""
    if k.endswith("_m"):
        return f"{v * 1e9:.2f}"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _cell(r, k):
    if k == "pareto":
        return "yes" if r[k] else ""
    if k == "aliasing":
        return "" if r.get("aliased") is None else (f"yes ({r['aliasing']})" if r["aliased"] else "no")
    return _fmt(r.get(k), k)


def _feed_text(sp):
    parts = [n for n in ("preview", "lead") if sp.get(n)]
    return "reference " + (" + ".join(parts) if parts else "fed as it comes")


def compare_markdown(res: CompareResult):
    """The table as Markdown, with the figures' reading (lengths in nm)."""
    sp = res.specimen
    s = res.summary
    head = ["pattern", "fraction", "line rate [Hz]", "time [s]", "PSNR [dB]", "SSIM", "tracking RMS [nm]",
            "tracking max [nm]", "visited", "time / raster", "raster same time [dB]", "gain [dB]",
            "instrument PSNR [dB]", "instrument SSIM", "instrument gain [dB]", "pitch [nm]", "period [nm]",
            "aliased", "Pareto"]
    keys = ["pattern", "fraction", "line_rate_Hz", "time_s", "psnr_db", "ssim", "tracking_error_rms_m",
            "tracking_error_max_m", "fraction_visited", "time_share", "raster_psnr_db", "gain_db",
            "instrument_psnr_db", "instrument_ssim", "instrument_gain_db", "path_pitch_m", "specimen_period_m",
            "aliasing", "pareto"]
    lines = [f"# afmscan compare: {os.path.basename(str(sp['source']))}", "",
             f"{sp['shape'][0]}×{sp['shape'][1]} px over {sp['size_m'][0] * 1e6:.3g} × {sp['size_m'][1] * 1e6:.3g} µm, "
             f"height range {sp['z_range_m'] * 1e9:.1f} nm; controller {sp['controller']} "
             f"({_feed_text(sp)}), reconstruction {sp['recon']}, seed {sp['seed']}"
             + (f", instrument {sp['instrument']['name']}" if sp.get("instrument") else "") + ".", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in res.rows:
        lines.append("| " + " | ".join(_cell(r, k) for k in keys) + " |")
    b = s["best_within_fifth"]
    lines += ["", "Tracking error: setpoint minus measured position over the recorded samples (both axes; the "
              "raster rows: fast axis over the traces). Gain: PSNR over the raster that takes the same time. "
              "Instrument: scored as the instrument would score it, against its simulated reference raster "
              "(afmscan.imaging.as_instrument).", ""]
    dp = sp.get("dominant_period")
    if dp and any(r.get("path_pitch_m") is not None for r in res.rows):
        lines += [f"Continuous paths: pitch (spacing of the passes) against the specimen's dominant period, "
                  f"{dp['period_m'] * 1e9:.1f} nm at {dp['angle_deg']:.0f}° (the highest peak of its 2-D spectrum); "
                  "aliased: the pitch is over half the period (nyquist) or a harmonic of the period lies within "
                  "one cycle per field of a multiple of the pass frequency (harmonic k), so the samples cannot "
                  "tell it from a slow trend (afmscan.imaging.aliasing).", ""]
    if b:
        lines.append(f"Best gain at no more than 1/5 of the full raster's time: **{b['label']}**, {b['time_s']:.2f} s "
                     f"({b['time_share']:.3f} of the raster), {b['psnr_db']:.2f} dB against {b['raster_psnr_db']:.2f} dB "
                     f"for the equal-time raster: **{b['gain_db']:+.2f} dB** (target +5 dB: "
                     f"{'met' if s['target_met'] else 'missed'}).")
    lines.append(f"Pareto front (time against PSNR): {', '.join(s['pareto'])}.")
    c = s.get("cache", {})
    if c:
        lines.append(f"{c.get('computed', 0)} case(s) computed, {c.get('cached', 0)} from the cache; "
                     f"wall time {s['wall_time_s']:.1f} s.")
    return "\n".join(lines) + "\n"


def compare_csv(res: CompareResult):
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(TABLE_COLUMNS + ("pareto",))
    for r in res.rows:
        w.writerow(["" if r.get(k) is None else (repr(r[k]) if isinstance(r[k], float) else r[k])
                    for k in TABLE_COLUMNS] + [int(bool(r["pareto"]))])
    return buf.getvalue()


def compare_json(res: CompareResult):
    return json.dumps({"specimen": res.specimen, "rows": res.rows, "summary": res.summary}, indent=2,
                      default=json_default, allow_nan=False)


def default_compare_dir(specimen_path):
    """``afmscan-out/<specimen name>-compare``: where ``afmscan compare`` writes without ``--out``
    (``afmscan image``'s folder for the specimen, :func:`afmscan.imaging.job.default_out_dir`, plus ``-compare``)."""
    return default_out_dir(specimen_path) + "-compare"


def check_compare_outputs(out_dir, force=False, specimen_path=None):
    """Refuse an output folder that cannot be written, before the comparison runs (``out_dir``
    None: :func:`default_compare_dir` of ``specimen_path``)."""
    if out_dir is None:
        out_dir = default_compare_dir(specimen_path)
    check_output(out_dir, overwrite=force, kind="folder", name="--out", parents=True)
    return os.path.abspath(os.fspath(out_dir))


def write_compare_outputs(res: CompareResult, out_dir, force=False, config_file=None):
    """Write the table (CSV, JSON, Markdown) and the two figures into ``out_dir``, whole or not at all
    (and the ``--config`` file, as ``config.toml``).

    Returns
    -------
    dict
        ``{file name: path}``.
    """
    out_dir = check_compare_outputs(out_dir, force)
    with atomic_dir(out_dir, overwrite=force, parents=True) as tmp:
        p = os.path.join
        write_text(p(tmp, "compare.csv"), compare_csv(res))
        write_text(p(tmp, "compare.json"), compare_json(res))
        write_text(p(tmp, "compare.md"), compare_markdown(res))
        plot_compare(p(tmp, "compare.png"), res.rows, title=os.path.basename(str(res.specimen["source"])))
        plot_examples(p(tmp, "examples.png"), res.rows, res.images, res.specimen["size_m"])
        if config_file is not None:
            with open(config_file, "rb") as src:
                write_text(p(tmp, CONFIG_COPY), src.read().decode("utf-8"))
    names = COMPARE_FILES + (() if config_file is None else ("config.toml",))
    return {f: os.path.join(out_dir, f) for f in names}
