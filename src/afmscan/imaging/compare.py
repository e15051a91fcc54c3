"""``afmscan compare``: every pattern x fraction x speed, scanned, reconstructed, ranked.

Each case is one :func:`afmscan.imaging.image_specimen` run (plan, scan on the truth plant
under the chosen controller, reconstruct, equal-time raster), so a case here is exactly
what ``afmscan image`` would report for the same options. The cases run through
:class:`afmscan._shared.sweeps.SweepRunner` (a dask local cluster by default, or an
existing scheduler; a progress bar; a result cache keyed by the case, the specimen, the
stage model and the code version, so a rerun only runs new cases). The full raster at each
line rate is a case of its own, the reference row.

Result rows (one per case): ``pattern, fraction, line_rate_Hz, time_s, psnr_db, ssim,
tracking_error_rms_m`` and the equal-time raster (``raster_psnr_db``, ``raster_ssim``,
``gain_db`` = PSNR over that raster), the visited fraction, the share of the full raster's
time, the Pareto front of quality against time, and the score as the instrument would give
it (``instrument_psnr_db``, ``instrument_ssim``, ``instrument_gain_db``: against the
simulated reference raster, :mod:`afmscan.imaging.as_instrument`). Every case runs on one
instrument profile (:mod:`afmscan.sim.instrument`), part of the cache key. A continuous path's
row also gives its pitch, the specimen's dominant period and whether the one aliases the other
(``path_pitch_m``, ``specimen_period_m``, ``aliased`` with its ``aliasing`` reason:
:mod:`afmscan.imaging.aliasing`).

This lives in :mod:`afmscan.imaging` rather than :mod:`afmscan.studies` because each case
is the imaging pipeline, which sits above the studies in the layer contract
(docs/architecture.md).
"""

from __future__ import annotations

import base64
import json
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .._shared.cache import cache_key, quantize
from .._shared.errors import InputError, ResourceLimitError
from .._shared.validate import check_choice, check_fraction
from .._shared.cache import source_digest
from .._shared.fileio import atomic_dir, check_output, write_text
from .._shared.jsonutil import json_default
from .._shared.sweeps import SweepRunner
from .._shared.validate import check_positive
from ..control import design_controller, MPCConfig
from ..plan.adaptive import AdaptiveConfig
from ..plan.planner import is_continuous, PATTERNS, plan_pattern
from ..recon.api import DEFAULT_METHOD, get_method
from ..sim.instrument import load_instrument
from ..sim.path_scan import check_nominal_speed, check_path_speed
from ..sim.reference_feed import ReferenceFeed
from ..stage.npxy100a import npxy100a
from ..stage.truth import truth_plant
from ..viz.compare_figure import plot_compare, plot_examples
from .job import CONFIG_COPY, default_out_dir
from .run import image_specimen
from .config import CONTROLLERS, DEFAULT_CONTROLLER, DEFAULT_LEVELLING, DEFAULT_SEED, LEVELLING
import csv
from dataclasses import asdict
from functools import partial
import io
from .aliasing import dominant_period, path_aliasing, path_pitch

__all__ = ["compare_patterns", "CompareResult", "DEFAULT_FRACTIONS", "DEFAULT_LINE_RATES_HZ", "DEFAULT_MAX_SIDE",
           "MAX_CASES", "TABLE_COLUMNS", "pareto_front", "write_compare_outputs", "COMPARE_FILES",
           "default_compare_shape", "default_compare_dir", "check_compare_outputs", "code_fingerprint",
           "case_key_extra"]

#: Fractions compared when none are given.
DEFAULT_FRACTIONS = (0.1, 0.2)
#: Line rates (tip speed ``2 W f``) compared when none are given.
DEFAULT_LINE_RATES_HZ = (1.0,)
#: A specimen larger than this on its long side is resampled down to it (unless ``shape`` is given).
DEFAULT_MAX_SIDE = 256
#: Most cases in one comparison.
MAX_CASES = 400
#: The table's columns, in order (CSV, Markdown).
TABLE_COLUMNS = ("pattern", "fraction", "line_rate_Hz", "time_s", "psnr_db", "ssim", "tracking_error_rms_m",
                 "tracking_error_max_m", "fraction_visited", "time_share", "raster_psnr_db", "raster_ssim",
                 "gain_db", "instrument_psnr_db", "instrument_ssim", "instrument_gain_db", "kind", "path_pitch_m",
                 "specimen_period_m", "aliased")
#: Files written into the output folder.
COMPARE_FILES = ("compare.csv", "compare.json", "compare.md", "compare.png", "examples.png")
_VERSION = 1


@dataclass(frozen=True)
class CompareResult:
    """What :func:`compare_patterns` produced.

    Attributes
    ----------
    rows : list of dict
        One per case (see :data:`TABLE_COLUMNS`), sorted by pattern, line rate, fraction.
    specimen : dict
        Source, grid, size, height range.
    images : dict
        ``{case label: reconstruction (m)}`` and ``"specimen"``; equal-time rasters under
        ``"raster@<label>"``.
    summary : dict
        Pareto front, the best gain over the equal-time raster at most 1/5 of the full
        raster's time, cache statistics, wall time.
    """

    rows: list
    specimen: dict
    images: dict = field(repr=False)
    summary: dict


def code_fingerprint():
    """Hash of the afmscan sources a case depends on: any change to them recomputes the cached cases."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    files = [os.path.join(root, pkg, name) for pkg in ("_shared", "stage", "plan", "recon", "io", "control", "sim",
                                                         "imaging")
             for name in sorted(os.listdir(os.path.join(root, pkg))) if name.endswith(".py")]
    return source_digest(*files)


def case_key_extra(spec, model, truth, mpc, instrument=None):
    """What every cached case of a comparison depends on besides the case itself: portable parts only.

    The code (source digest), the stage (:meth:`StageModel.fingerprint`), the truth plant and
    the MPC as configured, the instrument profile's parameters as its file gives them (its
    timing and height errors: floats read from TOML text, exact; default the default profile),
    and the specimen as the cases see it (read, levelled, resampled: computed floats) rounded
    to 1e-6 of its largest height (:func:`afmscan._shared.cache.quantize`), so that another
    CPU's last bits give the same key.
    """
    inst = load_instrument(instrument)
    spec_key = cache_key("specimen", quantize(spec.z_m, rel=1e-6), repr((spec.x_size_m, spec.y_size_m)))
    return {"kind": "compare-case", "version": _VERSION, "code": code_fingerprint(),
            "model": cache_key("model", model.fingerprint(), repr(truth.config))[:16],
            "specimen": spec_key[:16], "mpc": repr(mpc), "timing": repr(inst.timing), "z_errors": repr(inst.z)}


def default_compare_shape(shape):
    """The grid a comparison runs on: the specimen's, shrunk to :data:`DEFAULT_MAX_SIDE` on its long side."""
    rows, cols = shape
    side = max(rows, cols)
    if side <= DEFAULT_MAX_SIDE:
        return (rows, cols)
    k = DEFAULT_MAX_SIDE / side
    return (max(2, int(round(rows * k))), max(2, int(round(cols * k))))


def _b64(a):
    a = np.ascontiguousarray(a, np.float32)
    return {"shape": list(a.shape), "f32": base64.b64encode(a.tobytes()).decode("ascii")}


def _unb64(d):
    return np.frombuffer(base64.b64decode(d["f32"]), np.float32).reshape(d["shape"]).astype(float)


_CTRL = {}


def _controller(model, mpc):
    """The stage controller, designed once per worker process."""
    key = (model.fingerprint(), repr(mpc))
    if key not in _CTRL:
        if len(_CTRL) > 8:
            _CTRL.clear()
        _CTRL[key] = (model, design_controller(model, mpc))
    return _CTRL[key][1]


def _run_case(payload, case):
    """One case: an imaging run, reduced to its table row and its images (JSON-able)."""
    spec, model, mpc, inst = payload["specimen"], payload["model"], payload["mpc"], payload["instrument"]
    ctrl = _controller(model, mpc)
    adaptive = None
    if case.get("adaptive") is not None:
        adaptive = AdaptiveConfig(**case["adaptive"])
    t0 = time.perf_counter()
    run = image_specimen(spec, pattern=case["pattern"], fraction=case["fraction"], controller=case["controller"],
                         recon=case["recon"], line_rate_Hz=case["line_rate_Hz"], seed=case["seed"], model=model,
                         mpc=mpc, equal_time_raster=True, levelling=case["levelling"], stage_controller=ctrl,
                         adaptive=adaptive, feed=ReferenceFeed(case["preview"], case["lead"]), instrument=inst)
    r = run.report
    et = r["equal_time_raster"]
    rc = r["reconstruction"]
    tr = r["tracking"]
    raster_row = case["pattern"] == "raster"
    ai = _instrument_scores(r.get("as_instrument"), raster_row)
    row = {
        "pattern": case["pattern"], "fraction": 1.0 if raster_row else case["fraction"],
        "line_rate_Hz": case["line_rate_Hz"], "time_s": r["times_s"]["total"], "psnr_db": rc["psnr_db"],
        "ssim": rc["ssim"], "rel_error": rc["rel_error"], "tracking_error_rms_m": tr["rms_m"],
        "tracking_error_max_m": tr["max_m"], "fraction_visited": r["sampling"]["fraction"],
        "time_share": r["times_s"]["total"] / r["raster_time_s"], "speed_up": r["speed_up"],
        "raster_psnr_db": rc["psnr_db"] if raster_row else et["psnr_db"],
        "raster_ssim": rc["ssim"] if raster_row else et["ssim"],
        "raster_line_rate_Hz": case["line_rate_Hz"] if raster_row else et["line_rate_Hz"],
        "gain_db": 0.0 if raster_row else rc["psnr_db"] - et["psnr_db"],
        "kind": "raster" if raster_row else r["sampling"]["kind"], **ai,
        "times_s": r["times_s"], "n_samples": r["sampling"]["n_samples"],
        "path": r.get("path"), "lost_targets": len(r["lost_targets"]),
        "adaptive": None if r.get("adaptive") is None else {
            k: r["adaptive"][k] for k in ("n_rounds", "counts", "pipelined", "compute_cpu_s", "wait_s")},
        "path_pitch_m": _pitch(run.plan) if getattr(run.plan, "continuous", False) else None,
        "wall_s": time.perf_counter() - t0,
        "image": _b64(run.reconstruction_m),
        "raster_image": None if run.raster is None else _b64(run.raster.image_m),
    }
    return row


def _pitch(plan):
    return path_pitch(plan.positions_m, plan.shape, plan.size_m)


def _flag_aliasing(rows, period):
    """Each continuous row's specimen period and aliasing flag (:func:`afmscan.imaging.aliasing.path_aliasing`);
    None on the other rows."""
    for r in rows:
        if r.get("path_pitch_m") is None:
            r.update(path_pitch_m=None, specimen_period_m=None, aliased=None, aliasing=None)
            continue
        a = path_aliasing(r["path_pitch_m"], period)
        r.update(specimen_period_m=a["period_m"], aliased=a["aliased"], aliasing=a["reason"])


def _instrument_scores(scored, raster_row):
    """The row's score as the instrument gives it (``report["as_instrument"]``; None where absent):
    the reconstruction against the reference raster, and its gain over the equal-time raster
    scored alike; a raster row is scored as a raster (gain 0)."""
    got = (scored or {}).get("equal_time_raster" if raster_row else "reconstruction")
    gain = 0.0 if raster_row and got else (scored or {}).get("gain_db")
    return {"instrument_psnr_db": None if got is None else got["psnr_db"],
            "instrument_ssim": None if got is None else got["ssim"], "instrument_gain_db": gain}


def pareto_front(times, quality):
    """Indices of the cases no other case beats on both time (lower) and quality (higher), by time."""
    t = np.asarray(times, float)
    q = np.asarray(quality, float)
    order = np.lexsort((-q, t))
    front, best = [], -np.inf
    for i in order:
        if q[i] > best:
            front.append(int(i))
            best = q[i]
    return front


def _label(row):
    f = "" if row["pattern"] == "raster" else f" {row['fraction']:g}"
    return f"{row['pattern']}{f} @{row['line_rate_Hz']:g}Hz"


def _est_cost(case, rows):
    """Rough simulated seconds of a case (the longest are sent first)."""
    p, f, lr = case["pattern"], case["fraction"], case["line_rate_Hz"]
    if p == "raster":
        return rows / lr
    per = {"random": 60.0, "mupath": 2.5, "adaptive": 3.0, "lines": 1.2}.get(p, 1.1)
    return per * f * rows / lr * 2


def compare_patterns(specimen, patterns=None, fractions=None, line_rates_Hz=None,
                     shape=None, controller=None, recon=None, seed=None, model=None, mpc=None, levelling=None,
                     runner=None, progress=True, adaptive=None, feed=None, instrument=None):
    """Compare scan patterns on one specimen: quality against time, and the equal-time raster.

    Parameters
    ----------
    specimen : Specimen
    patterns : sequence of str, optional
        Default: every pattern (:data:`afmscan.plan.planner.PATTERNS`).
    fractions : sequence of float, optional
        Share of the grid's pixels each pattern visits (the raster always visits all; default
        :data:`DEFAULT_FRACTIONS`).
    line_rates_Hz : sequence of float, optional
        Scan speeds as raster line rates (tip speed ``2 W f``); each also gives a full
        raster reference row (default :data:`DEFAULT_LINE_RATES_HZ`).
    shape : (int, int), optional
        Grid of the comparison (default :func:`default_compare_shape` of the specimen's).
    controller : {"mpc", "linear"}, optional
        Default :data:`afmscan.imaging.config.DEFAULT_CONTROLLER`.
    recon : str, optional
        Reconstruction method (default the library's).
    seed : int, optional
        Default :data:`afmscan.imaging.config.DEFAULT_SEED`.
    model : StageModel, optional
    mpc : MPCConfig, optional
    levelling : str, optional
        Default :data:`afmscan.imaging.config.DEFAULT_LEVELLING`.
    runner : SweepRunner, optional
        Default: ``SweepRunner(progress=progress)`` (local dask cluster, default cache).
    progress : bool
    adaptive : AdaptiveConfig, optional
        Options of the ``adaptive`` pattern's cases (default: the library's).
    feed : ReferenceFeed, optional
        Preview and lead of the references known ahead, for every case (the adaptive rounds'
        ramps too) and its equal-time raster (default ``ReferenceFeed()``: neither).
    instrument : str or Instrument, optional
        The instrument profile of every case (:mod:`afmscan.sim.instrument`; default
        :data:`~afmscan.sim.instrument.DEFAULT_INSTRUMENT`, ``"ideal"`` the model before
        profiles): its timing at each line rate and its height errors.

    Returns
    -------
    CompareResult
    """
    t_wall = time.perf_counter()
    fractions = DEFAULT_FRACTIONS if fractions is None else fractions
    line_rates_Hz = DEFAULT_LINE_RATES_HZ if line_rates_Hz is None else line_rates_Hz
    controller = DEFAULT_CONTROLLER if controller is None else controller
    seed = DEFAULT_SEED if seed is None else seed
    levelling = DEFAULT_LEVELLING if levelling is None else levelling
    pats = list(PATTERNS if patterns is None else patterns)
    if not pats:
        raise InputError("--patterns is empty")
    for p in pats:
        if p not in PATTERNS:
            raise InputError(f"--patterns: unknown pattern {p!r}; use some of {', '.join(PATTERNS)}")
    if len(set(pats)) != len(pats):
        raise InputError("--patterns names a pattern twice")
    fr = [check_fraction(f, "--fractions") for f in fractions]
    if not fr:
        raise InputError("--fractions is empty")
    lrs = [check_positive(v, "--line-rates", "Hz") for v in line_rates_Hz]
    if not lrs:
        raise InputError("--line-rates is empty")
    if controller not in CONTROLLERS:
        raise InputError(f"--controller must be {' or '.join(CONTROLLERS)}, got {controller!r}")
    check_choice("levelling", levelling, LEVELLING)
    if adaptive is not None and "adaptive" not in pats:
        raise InputError("--first-round, --round-size and --no-pipeline apply to the adaptive pattern: "
                         "add adaptive to --patterns")
    recon = recon or DEFAULT_METHOD
    get_method(recon)
    model = model or npxy100a()
    mpc = mpc or MPCConfig()
    feed = ReferenceFeed() if feed is None else feed
    inst = load_instrument(instrument)
    grid = tuple(shape) if shape is not None else default_compare_shape(specimen.shape)
    spec = specimen.resampled(grid) if grid != specimen.shape else specimen
    truth = truth_plant(model)
    cases = []
    for lr in lrs:
        for p in pats:
            if is_continuous(p):
                check_nominal_speed(inst.with_line_rate(lr).scan_speed_m_per_s(spec.x_size_m), lr, model, truth, p)
            for f in ([1.0] if p == "raster" else fr):
                case = {"pattern": p, "fraction": float(f), "line_rate_Hz": float(lr), "controller": controller,
                        "recon": recon, "seed": int(seed), "levelling": levelling,
                        "preview": bool(feed.preview), "lead": bool(feed.lead)}
                if p == "adaptive" and adaptive is not None:
                    case["adaptive"] = asdict(adaptive)
                cases.append(case)
    if len(cases) > MAX_CASES:
        raise ResourceLimitError(f"{len(cases)} cases is over the limit of {MAX_CASES}: fewer patterns, "
                                 f"fractions or line rates")
    # fail early on what a plan would refuse (fractions out of reach, paths too fast): plan every
    # continuous case here, in this process; target plans cannot fail once the fraction is valid
    _check_plans(spec, cases, model, truth, inst)
    key_extra = case_key_extra(spec, model, truth, mpc, inst)

    payload = {"specimen": spec, "model": model, "mpc": mpc, "instrument": inst}
    fn = partial(_run_case, payload)
    order = sorted(range(len(cases)), key=lambda i: -_est_cost(cases[i], grid[0]))
    runner = runner or SweepRunner(progress=progress)
    results = runner(fn, [cases[i] for i in order], key_extra=key_extra)
    rows = [None] * len(cases)
    for i, res in zip(order, results):
        rows[i] = res
    images = {"specimen": LEVELLING[levelling](np.asarray(spec.z_m, float))}
    for r in rows:
        images[_label(r)] = _unb64(r.pop("image"))
        ri = r.pop("raster_image")
        if ri is not None:
            images["raster@" + _label(r)] = _unb64(ri)
    period = dominant_period(images["specimen"], (spec.x_size_m, spec.y_size_m))
    _flag_aliasing(rows, period)
    rank = {p: i for i, p in enumerate(PATTERNS)}
    rows.sort(key=lambda r: (r["line_rate_Hz"], rank[r["pattern"]], r["fraction"]))
    front = pareto_front([r["time_s"] for r in rows], [r["psnr_db"] for r in rows])
    for i, r in enumerate(rows):
        r["pareto"] = i in front
        r["label"] = _label(r)
    summary = _summarise(rows, front)
    summary["cache"] = dict(runner.last_stats)
    summary["wall_time_s"] = time.perf_counter() - t_wall
    info = {"source": spec.source, "shape": list(spec.shape), "size_m": [spec.x_size_m, spec.y_size_m],
            "z_range_m": float(np.ptp(images["specimen"])), "levelled": levelling, "controller": controller,
            "recon": recon, "seed": seed, "preview": bool(feed.preview), "lead": bool(feed.lead),
            "instrument": {"name": inst.name, "file": inst.path},
            "dominant_period": {k: period[k] for k in ("period_m", "angle_deg", "peak_share")}}
    return CompareResult(rows, info, images, summary)


def _check_plans(spec, cases, model, truth, inst):
    for c in cases:
        if not is_continuous(c["pattern"]):
            continue
        speed = inst.with_line_rate(c["line_rate_Hz"]).scan_speed_m_per_s(spec.x_size_m)
        try:
            plan = plan_pattern(spec.shape, (spec.x_size_m, spec.y_size_m), c["pattern"], c["fraction"], c["seed"],
                                speed_m_per_s=speed, Ts_s=model.Ts_s)
            check_path_speed(plan, model, truth)
        except InputError as exc:
            raise type(exc)(f"{c['pattern']} at fraction {c['fraction']:g}, {c['line_rate_Hz']:g} Hz: {exc}") from None


def _summarise(rows, front):
    sub = [r for r in rows if r["pattern"] != "raster"]
    fifth = [r for r in sub if r["time_share"] <= 0.2]
    best = max(fifth, key=lambda r: r["gain_db"]) if fifth else None
    return {
        "pareto": [rows[i]["label"] for i in front],
        "best_within_fifth": None if best is None else {
            k: best[k] for k in ("label", "pattern", "fraction", "line_rate_Hz", "time_s", "time_share", "psnr_db",
                                 "raster_psnr_db", "gain_db")},
        "target_gain_db": 5.0,
        "target_met": bool(best is not None and best["gain_db"] >= 5.0),
        "n_cases": len(rows),
    }


# ----------------------------------------------------------------------------------------
# files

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
