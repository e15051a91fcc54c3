"""The main job: image a specimen by sub-sampling on the MPC-controlled stage.

:func:`image_specimen` runs the whole pipeline and returns an :class:`ImagingRun`;
:func:`afmscan.imaging.outputs.write_outputs` writes its files into a folder, whole or not
at all. The command ``afmscan image`` is a thin layer over both.

1. read and level the specimen (plane fit, then median-of-rows alignment);
2. plan the sub-sampling pattern; 3. simulate the scan on the truth plant under the MPC
(FGM); 4. reconstruct; 5. simulate a raster of the same pixel count on the same stage at
the line rate that takes as long as the sub-sampled scan (quality at equal time);
6. report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .._shared.errors import InputError
from .._shared.validate import check_shape
from ..control import MPCConfig, design_controller
from ..io.level import LEVELLING, apply_levelling
from ..plan.planner import is_continuous, plan_pattern
from ..recon.api import reconstruct
from ..recon.budget import check_recon_budget
from ..recon.metrics import image_metrics
from ..recon.path_drift import correct_trace_drift
from ..sim.instrument import load_instrument
from .as_instrument import path_referencing_on, reference_raster, reference_samples, score_as_instrument_run
from ..sim.raster import raster_time_s, simulate_raster
from ..sim.reference_feed import ReferenceFeed
from ..sim.path_scan import check_nominal_speed, check_path_speed, simulate_path
from ..sim.scan import STATES, simulate_scan
from ..sim.sim_budget import check_line_rate
from ..stage.npxy100a import npxy100a
from ..stage.truth import truth_plant
from .config import ImageConfig
from .report import versions
from ..recon.uncertainty import no_uncertainty, sigma_source, truth_calibration
from ..sim.adaptive_scan import simulate_adaptive_scan
from ..sim.scan import ScanResult
import threading

__all__ = ["ImagingRun", "image_specimen", "check_run", "LEVELLING", "ImageConfig"]

#: Fewest pixels a sub-sampled scan must measure for a reconstruction.
MIN_SAMPLES = 3


def _tracking(scan, raster=None):
    """Tracking error of the recorded samples: setpoint minus measured position.

    Targets and paths: both axes (2-D norm) over the recorded samples; a raster: the fast
    axis over the traces (:class:`afmscan.sim.raster.RasterResult`)."""
    if raster is not None:
        return {"rms_m": raster.tracking_error_rms_m, "max_m": None, "over": "raster traces, fast axis"}
    return {"rms_m": scan.stats.get("tracking_error_rms_m"), "max_m": scan.stats.get("tracking_error_max_m"),
            "over": "recorded samples, both axes"}


def _adaptive_report(plan, scan):
    """The rounds of an adaptive run: per round its μ-paths, data used, times and computing."""
    st = scan.stats["adaptive"]
    keep = ("round", "n_targets", "a_priori", "data_rounds", "n_samples_used", "t_start_s", "t_end_s",
            "compute_s", "wait_s", "travel_m")
    return {**{k: st[k] for k in ("n_rounds", "counts", "pipelined", "n_budget", "n_unplaced", "compute_cpu_s", "wait_s",
                                  "overlap_margin_min_s", "estimate", "config")},
            "rounds": [{k: r[k] for k in keep} for r in plan.rounds["records"]]}


def _uncertainty_report(z, recon_m, recon_res, scan, method):
    """The report's ``uncertainty``: the std's size and its calibration against the specimen
    over the unsampled pixels (:func:`afmscan.recon.uncertainty.truth_calibration`), or why
    there is none."""
    if method is None:
        return {"available": False, "method": "raster", "why": "no uncertainty: a raster measures every pixel"}
    if recon_res is None or recon_res.uncertainty_m is None:
        return no_uncertainty(method if method != "auto" or recon_res is None else f"auto ({recon_res.method})")
    sd = recon_res.uncertainty_m
    s = scan.samples
    pr = recon_res.params
    return {"available": True, "method": recon_res.method, "file": "uncertainty.npy", "units": "m",
            **sigma_source(recon_res),
            "mean_std_m": float(np.mean(sd)), "median_std_m": float(np.median(sd)), "max_std_m": float(np.max(sd)),
            "mc_rel_error": pr.get("uncertainty_rel_mc_error"),
            "fit": {k: pr[k] for k in ("range_px", "smoothing", "sigma_n_m", "prior_std_m") if k in pr}
            | {k: v for k, v in (pr.get("fit") or {}).items() if k in ("smoothing_fitted", "smoothing_raised")},
            "calibration": truth_calibration(z, recon_m, sd, s["row"], s["col"])}


@dataclass(frozen=True)
class ImagingRun:
    """Everything one imaging run produced (arrays in metres)."""

    specimen_z_m: np.ndarray = field(repr=False)
    size_m: tuple
    plan: object = field(repr=False)
    scan: object = field(repr=False)
    reconstruction_m: np.ndarray = field(repr=False)
    raster: object = field(repr=False)
    report: dict
    du_max_V: float
    sensor_m_per_V: float
    reference_m: np.ndarray | None = field(default=None, repr=False)
    #: The reconstruction's per-pixel posterior std, metres (``gmrf``), else None.
    uncertainty_m: np.ndarray | None = field(default=None, repr=False)


class _RasterThread:
    """``fn(*args, cancel=event, **kw)`` in a thread, timed; :meth:`result` re-raises its error."""

    def __init__(self, fn, *args, **kw):
        self._cancel = threading.Event()
        self._out = None
        self._err = None

        def target():
            t0 = time.perf_counter()
            try:
                self._out = (fn(*args, cancel=self._cancel, **kw), time.perf_counter() - t0)
            except BaseException as exc:            # handed to the caller by result()
                self._err = exc

        self._thread = threading.Thread(target=target, name="afmscan-raster", daemon=True)
        self._thread.start()

    def result(self):
        """The function's value and its wall time in seconds (waits for it)."""
        self._thread.join()
        if self._err is not None:
            raise self._err
        return self._out

    def stop(self):
        """Ask the function to stop and wait for it (an error in the caller, or Ctrl-C)."""
        self._cancel.set()
        self._thread.join()


def check_run(specimen, config, model=None):
    """Check the settings that depend on the specimen (grid, samples, line rate, the
    reconstruction's budget) before anything is simulated; raises InputError.

    :func:`image_specimen` calls it first; a batch of files calls it for every file before
    the first run (:func:`afmscan.imaging.batch.plan_batch`).
    """
    cfg = config.check()
    model = model or npxy100a()
    rows0, cols0 = check_shape(cfg.shape, "--shape") if cfg.shape is not None else specimen.z_m.shape
    if cfg.pattern != "raster" and cfg.fraction * rows0 * cols0 < MIN_SAMPLES:
        raise InputError(f"--fraction {cfg.fraction:g} of {rows0} x {cols0} px samples about "
                         f"{cfg.fraction * rows0 * cols0:.1f} pixels; a reconstruction needs at least {MIN_SAMPLES}: "
                         f"use a larger --shape or --fraction")
    check_line_rate(cfg.line_rate_Hz, cols0, model.Ts_s)
    check_recon_budget((rows0, cols0), cfg.method, f"--recon {cfg.method} on {rows0} x {cols0} px")
    return cfg


def image_specimen(specimen, config=None, *, model=None, stage_controller=None, kernels_ready=None, progress=False,
                   **changes):
    """Run the imaging pipeline on a specimen.

    Parameters
    ----------
    specimen : Specimen
        From :func:`afmscan.io.read.read_specimen` (heights in metres, physical size).
    config : ImageConfig, optional
        Every setting of the run (:class:`afmscan.imaging.config.ImageConfig`; default: the
        library's defaults).
    model : StageModel, optional
        Default: the built-in NPXY100A.
    stage_controller : StageController, optional
        A controller already designed for ``model`` and ``config.mpc`` (saves the design when
        many runs share one).
    kernels_ready : callable, optional
        Called with ``"plan"``, ``"scan"`` and ``"recon"`` before each of those stages; the
        first-run warm-up of :mod:`afmscan.imaging.warmup` passes its ``wait`` here, so that a
        stage uses the kernels the second process has just compiled.
    progress : bool
        Progress bars of the scan.
    **changes
        Fields of :class:`ImageConfig` that replace ``config``'s (``pattern="raster"``,
        ``seed=3``...); an unknown name is an InputError.

    Notes
    -----
    The settings (fields of :class:`~afmscan.imaging.config.ImageConfig`): ``pattern`` a target
    pattern (``mupath``, ``random``, ``lines``, ``raster``, ``adaptive``) or a continuous path
    (:mod:`afmscan.plan.paths`); ``fraction`` the share of the grid's pixels visited (ignored for
    ``raster``); ``line_rate_Hz`` the raster line rate that sets the scan speed (tip speed
    ``2 W f`` along μ-paths, lines and paths) and the reference raster time; ``shape`` the
    simulated grid (default the specimen's); ``timing`` default the instrument's (its
    ``line_rate_Hz`` replaced); ``instrument`` a shipped profile name (default
    ``"npxy100a-2019"``; ``"ideal"`` the model before profiles), a TOML file or an
    :class:`Instrument`.

    ``path_reference`` ("auto", "max", "none") references each path's samples to its own
    maximum after a global creep detrend before the reconstruction (the seed authors'
    processing, :func:`afmscan.recon.reference_level.reference_mupaths`); ``"auto"``: for path
    patterns on an instrument with z drift or per-path errors
    (:func:`afmscan.imaging.as_instrument.path_referencing_on`). ``path_offsets`` estimates a
    height offset and slope per μ-path from the surface's continuity between paths and removes
    them first (:func:`afmscan.recon.path_offsets.correct_path_offsets`; path patterns only;
    after the referencing). ``as_instrument`` also simulates the instrument's 1 Hz reference
    raster and scores the reconstruction and the equal-time raster against it by the
    instrument's protocol (options ``scoring``; :mod:`afmscan.imaging.as_instrument`).

    ``levelling``: plane fit (default); plane fit then median-of-rows alignment (what Gwyddion
    users apply to raw data with line offsets; it shifts every row whose median falls on a
    feature, so it corrupts gratings whose features fill about half of each row, such as the
    CS-20NG sample); or mean removal only. ``frame_time_s``: duration of a continuous path's
    trace (or of a raster frame) instead of ``line_rate_Hz`` (the report's ``line_rate_Hz`` is
    then the equivalent line rate). ``path_params``: ``bands`` of the cycloid, ``angle_rad`` of
    the rotated lines. ``adaptive``: options of ``pattern="adaptive"`` (default
    :class:`afmscan.plan.adaptive.AdaptiveConfig`): the μ-paths are chosen round by round from
    the samples so far (:func:`afmscan.sim.adaptive_scan.simulate_adaptive_scan`), the final
    image by ``recon``. ``feed``: how references known in advance are fed to the controller
    (preview over the horizon, lead by the closed loop's lag; default ``ReferenceFeed()``,
    neither; :mod:`afmscan.sim.reference_feed`); the equal-time raster gets the same feed.

    Returns
    -------
    ImagingRun

    Examples
    --------
    >>> from afmscan.imaging import ImageConfig, image_specimen
    >>> from afmscan.sim.specimens import cs20ng_grating
    >>> run = image_specimen(cs20ng_grating((32, 32)), ImageConfig(fraction=0.25, recon="linear"),
    ...                      instrument="ideal")                    # doctest: +SKIP
    >>> run.report["sampling"]["pattern"]                           # doctest: +SKIP
    'mupath'
    """
    ready = kernels_ready or (lambda stage: True)
    t_wall = time.perf_counter()
    cfg = ImageConfig.from_changes(config, **changes).check()
    (pattern, fraction, controller, line_rate_Hz, frame_time_s, seed, shape, levelling, mpc, adaptive, feed,
     instrument, path_reference, path_offsets, as_instrument, scoring, timing, path_params) = (
        cfg.pattern, cfg.fraction, cfg.controller, cfg.line_rate_Hz, cfg.frame_time_s, cfg.seed, cfg.shape,
        cfg.levelling, cfg.mpc, cfg.adaptive, cfg.feed, cfg.instrument, cfg.path_reference, cfg.path_offsets,
        cfg.as_instrument, cfg.scoring, cfg.timing, cfg.path_params)
    recon, equal_time_raster = cfg.method, cfg.equal_time_raster
    continuous = is_continuous(pattern)
    model = model or npxy100a()
    check_run(specimen, cfg, model)
    spec = specimen.resampled(shape) if shape is not None and tuple(shape) != specimen.z_m.shape else specimen
    z = apply_levelling(np.asarray(spec.z_m, float), levelling)
    size = (float(spec.x_size_m), float(spec.y_size_m))
    rows, cols = z.shape
    if frame_time_s is not None and pattern == "raster":
        line_rate_Hz = rows / float(frame_time_s)
    inst = load_instrument(instrument)
    timing = replace(timing or inst.timing, line_rate_Hz=float(line_rate_Hz))
    z_errors = inst.z
    t0 = time.perf_counter()
    ctrl = stage_controller if stage_controller is not None else design_controller(model, mpc or MPCConfig())
    t_design = time.perf_counter() - t0
    feed = ReferenceFeed() if feed is None else feed
    truth = truth_plant(model)
    walls = {"design": t_design}

    t0 = time.perf_counter()
    ready("plan")
    if continuous and frame_time_s is None:
        check_nominal_speed(timing.scan_speed_m_per_s(size[0]), line_rate_Hz, model, truth, pattern)
    if pattern == "adaptive":                   # planned round by round inside the scan

        walls["plan"] = 0.0
        t0 = time.perf_counter()
        ready("scan")
        plan, scan = simulate_adaptive_scan(z, size, ctrl, truth, timing, controller, seed, fraction,
                                            config=adaptive, progress=progress, feed=feed, z_errors=z_errors)
    else:
        plan = plan_pattern(z.shape, size, pattern, fraction, seed, Ts_s=model.Ts_s,
                            speed_m_per_s=None if frame_time_s is not None else timing.scan_speed_m_per_s(size[0]),
                            frame_time_s=frame_time_s if continuous else None, **(path_params or {}))
        if continuous:
            check_path_speed(plan, model, truth, "--frame-time" if frame_time_s is not None else "--line-rate")
            line_rate_Hz = plan.speed_m_per_s / (2.0 * size[0])        # the equivalent line rate
        walls["plan"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        ready("scan")
        if pattern == "raster":
            raster_full = simulate_raster(z, size, ctrl, truth, line_rate_Hz, controller, seed,
                                          timing.height_noise_m_rms, progress=progress,
                                          z_bandwidth_Hz=timing.z_bandwidth_Hz,
                                          z_descent_max_m_per_s=timing.z_descent_max_m_per_s, feed=feed,
                                          z_errors=z_errors)
            scan = None
            recon_m = raster_full.image_m
            total = raster_full.time_s
            times = {k: 0.0 for k in STATES}
            times["scan"] = total
            times["total"] = total
        elif continuous:
            scan = simulate_path(plan, z, ctrl, truth, timing, controller, seed, progress=progress, check_speed=False,
                                 feed=feed, z_errors=z_errors)
        else:
            scan = simulate_scan(plan, z, ctrl, truth, timing, controller, seed, progress=progress, feed=feed,
                                 z_errors=z_errors)
    if scan is not None:
        times = scan.times_s
        total = times["total"]
    walls["scan"] = time.perf_counter() - t0

    raster = None
    equal_rate = rows / total
    raster_job = ref_job = None
    referenced = scan is not None and (path_reference == "max" or (
        path_reference == "auto" and path_referencing_on(inst, pattern)))
    if equal_time_raster and pattern != "raster":
        # The raster and the reconstruction are independent: the raster runs in a second
        # thread (its kernel releases the GIL) while the reconstruction runs here, so the
        # two share the machine's cores instead of following one another. Its own seed and
        # state: the result is the same as run after the reconstruction.
        raster_job = _RasterThread(simulate_raster, z, size, ctrl, truth, equal_rate, controller, seed + 1,
                                   timing.height_noise_m_rms, z_bandwidth_Hz=timing.z_bandwidth_Hz,
                                   z_descent_max_m_per_s=timing.z_descent_max_m_per_s, feed=feed,
                                   z_errors=z_errors)
    if as_instrument:                  # the instrument's reference raster, likewise beside the reconstruction
        ref_job = _RasterThread(reference_raster, z, size, model.Ts_s, inst, seed + 7919, scoring,
                                truth.config.sensor_noise_m_rms)
    reference_m = None
    try:
        t0 = time.perf_counter()
        recon_res = drift_res = None
        if scan is not None:
            ready("recon")
            s = scan.samples
            if len(s["row"]) < 3:
                raise InputError("the scan measured fewer than 3 samples: every target was lost")
            heights = reference_samples(s) if referenced else s["height_m"]
            if continuous and cfg.path_drift:        # the trace's z drift, removed when held-out data agree
                drift_res = correct_trace_drift(heights, s["row"], s["col"], s["t_s"], z.shape, seed=seed)
                heights = drift_res.heights_m
            recon_res = reconstruct(heights, s["row"], s["col"], z.shape, method=recon, return_info=True,
                                    path_offsets=path_offsets, uncertainty=cfg.uncertainty)
            recon_m = recon_res.image
        walls["reconstruct"] = time.perf_counter() - t0
        if raster_job is not None:
            raster, walls["raster"] = raster_job.result()
            walls["raster_wait"] = time.perf_counter() - t0 - walls["reconstruct"]
        else:
            walls["raster"] = 0.0
        if ref_job is not None:
            reference_m, walls["reference_raster"] = ref_job.result()
    finally:
        for job in (raster_job, ref_job):
            if job is not None:
                job.stop()
    scored = None
    if reference_m is not None:
        t0 = time.perf_counter()
        if pattern == "raster":         # the run is a raster: scored as one
            scored = score_as_instrument_run(reference_m, None, recon_m, scoring)
        else:
            scored = score_as_instrument_run(reference_m, recon_m, None if raster is None else raster.image_m,
                                             scoring)
        walls["score"] = time.perf_counter() - t0

    full_raster_s = raster_time_s(rows, line_rate_Hz)
    q = image_metrics(z, recon_m)
    report = {
        "specimen": {"source": spec.source, "channel": spec.channel, "shape": [rows, cols],
                     "size_m": list(size), "pixel_size_m": [size[1] / rows, size[0] / cols],
                     "z_range_m": float(np.ptp(z)), "levelled": levelling},
        "sampling": {"pattern": pattern, "kind": "continuous path" if continuous else "targets",
                     "fraction_target": fraction if pattern != "raster" else 1.0,
                     "fraction": plan.fraction, "n_targets": plan.n_targets,
                     "n_samples": int(len(scan.samples["row"])) if scan is not None else rows * cols,
                     "ordering": plan.ordering, "travel_m": plan.travel_m,
                     "mupath_length_px": int(plan.segments[:, 2].max()) if plan.n_targets else 0},
        "times_s": dict(times),
        "time_shares": {k: times[k] / total for k in (*STATES, "compute") if k in times} if total > 0 else {},
        "line_rate_Hz": line_rate_Hz,
        "raster_time_s": full_raster_s,
        "speed_up": full_raster_s / total,
        "reconstruction": {"method": recon if pattern != "raster" else "raster (binned)", **q,
                           "path_reference": "max" if referenced else "none",
                           "path_offsets": recon_res.params.get("path_offsets") if recon_res is not None else None,
                           "path_drift": drift_res.summary() if drift_res is not None else None,
                           **({"choice": recon_res.summary()} if recon_res is not None and recon == "auto"
                              else {})},
        "uncertainty": _uncertainty_report(z, recon_m, recon_res, scan, recon if pattern != "raster" else None),
        "tracking": _tracking(scan, raster_full if pattern == "raster" else None),
        "path": plan.summary() if continuous else None,
        "adaptive": _adaptive_report(plan, scan) if pattern == "adaptive" else None,
        "equal_time_raster": None if raster is None else {
            "line_rate_Hz": equal_rate, "time_s": raster.time_s,
            "tracking_error_rms_m": raster.tracking_error_rms_m,
            "unfilled_fraction": raster.unfilled_fraction, **image_metrics(z, raster.image_m)},
        "controller": {"kind": controller, "horizon": ctrl.config.horizon, "gamma": ctrl.config.gamma,
                       "J_max": ctrl.config.J_max, "kappa": ctrl.kappa, "du_max_V": model.du_max_V,
                       "feed": feed.summary(ctrl),
                       **({} if scan is None else {k: scan.stats[k] for k in (
                           "constraint_active_fraction", "fgm_iterations_mean", "n_lost",
                           "move_time_median_s", "move_time_max_s")})},
        "lost_targets": [] if scan is None else scan.lost_targets.tolist(),
        "instrument": {"name": inst.name, "file": inst.path},
        "as_instrument": scored,
        "seed": seed,
        "versions": versions(),
        "wall_time_s": {**walls, "total": time.perf_counter() - t_wall},
    }
    if continuous:
        report["path"].update({k: scan.stats[k] for k in (
            "start_settled", "measured_fraction", "z_lag_px", "tracking_error_true_rms_m",
            "tracking_error_true_max_m")})
    if scan is None:   # a raster run: record its own trajectory as the "scan"

        traj = raster_full.trajectory
        empty = {k: np.zeros(0) for k in ("row", "col", "true_row", "true_col", "planned_row",
                                           "planned_col", "height_m", "t_s", "target")}
        scan = ScanResult(empty, times, np.zeros(0, np.int64), np.zeros(0), traj, {"n_lost": 0})
    return ImagingRun(z, size, plan, scan, recon_m, raster, report, model.du_max_V, model.sensor_m_per_V, reference_m,
                      None if recon_res is None else recon_res.uncertainty_m)
