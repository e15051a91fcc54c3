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
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .._shared.cache import cache_key, quantize
from .._shared.errors import InputError, ResourceLimitError
from .._shared.validate import check_choice, check_fraction
from .._shared.cache import source_digest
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
from .run import image_specimen
from .config import CONTROLLERS, DEFAULT_CONTROLLER, DEFAULT_LEVELLING, DEFAULT_SEED, LEVELLING
from dataclasses import asdict
from functools import partial
from .aliasing import dominant_period, path_aliasing, path_pitch

__all__ = ["compare_patterns", "CompareResult", "DEFAULT_FRACTIONS", "DEFAULT_LINE_RATES_HZ", "DEFAULT_MAX_SIDE",
           "MAX_CASES", "TABLE_COLUMNS", "pareto_front",
           "default_compare_shape", "code_fingerprint",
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
