"""The main job: image a specimen by sub-sampling on the MPC-controlled stage.

:func:`image_specimen` runs the whole pipeline and returns an :class:`ImagingRun`;
:func:`write_outputs` writes its files into a folder, whole or not at all. The command
``afmscan image`` is a thin layer over both.

1. read and level the specimen (plane fit, then median-of-rows alignment);
2. plan the sub-sampling pattern; 3. simulate the scan on the truth plant under the MPC
(FGM); 4. reconstruct; 5. simulate a raster of the same pixel count on the same stage at
the line rate that takes as long as the sub-sampled scan (quality at equal time);
6. report.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import tempfile
import time
from dataclasses import dataclass, field, replace

import numpy as np

from . import __version__
from .control import MPCConfig, design_controller
from .io.level import align_rows_median, level_plane
from .plan.planner import plan_scan
from .recon.api import DEFAULT_METHOD, reconstruct
from .recon.metrics import image_metrics
from .sim.raster import raster_time_s, simulate_raster
from .sim.scan import STATES, ScanTiming, simulate_scan
from .stage.npxy100a import npxy100a
from .stage.truth import truth_plant
from .jsonutil import json_default as _json_default

__all__ = ["ImagingRun", "image_specimen", "write_outputs", "OUTPUT_FILES"]

LEVELLING = {
    "plane+rows": lambda z: align_rows_median(level_plane(z)),
    "plane": level_plane,
    "none": lambda z: np.asarray(z, float) - np.mean(z),
}

OUTPUT_FILES = ("reconstruction.png", "reconstruction.npy", "reconstruction.gwy", "samples.csv",
                "report.json", "report.md", "run.rrd")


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


def _versions():
    import rerun
    import scipy

    return {"afmscan": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "rerun-sdk": rerun.__version__}


def image_specimen(specimen, pattern="mupath", fraction=0.1, controller="mpc", recon=DEFAULT_METHOD,
                   line_rate_Hz=1.0, seed=0, shape=None, model=None, mpc=None, timing=None,
                   equal_time_raster=True, levelling="plane", progress=False):
    """Run the imaging pipeline on a specimen.

    Parameters
    ----------
    specimen : Specimen
        From :func:`afmscan.io.specimen.read_specimen` (heights in metres, physical size).
    pattern : {"mupath", "random", "lines", "raster"}
    fraction : float
        Sampled fraction (ignored for ``raster``).
    controller : {"mpc", "linear"}
    recon : str
        Reconstruction method (see ``afmscan.recon.api.METHODS``).
    line_rate_Hz : float
        Raster line rate that sets the μ-path scan speed and the reference raster time.
    seed : int
    shape : (int, int), optional
        Pixel grid of the simulated scan (default: the specimen's own).
    model : StageModel, optional
        Default: the built-in NPXY100A.
    mpc : MPCConfig, optional
    timing : ScanTiming, optional
    equal_time_raster : bool
        Also simulate the raster that takes as long as the sub-sampled scan.
    levelling : {"plane", "plane+rows", "none"}
        How the specimen is levelled before it is scanned: plane fit (default); plane fit
        then median-of-rows alignment (what Gwyddion users apply to raw data with line
        offsets; it shifts every row whose median falls on a feature, so it corrupts
        gratings whose features fill about half of each row, such as the CS-20NG sample);
        or mean removal only.

    Returns
    -------
    ImagingRun
    """
    t_wall = time.perf_counter()
    model = model or npxy100a()
    spec = specimen.resampled(shape) if shape is not None and tuple(shape) != specimen.z_m.shape else specimen
    if levelling not in LEVELLING:
        raise ValueError(f"unknown levelling {levelling!r}; use one of {', '.join(LEVELLING)}")
    z = LEVELLING[levelling](np.asarray(spec.z_m, float))
    size = (float(spec.x_size_m), float(spec.y_size_m))
    timing = replace(timing or ScanTiming(), line_rate_Hz=float(line_rate_Hz))
    ctrl = design_controller(model, mpc or MPCConfig())
    truth = truth_plant(model)
    rows, cols = z.shape
    walls = {}

    t0 = time.perf_counter()
    plan = plan_scan(z.shape, size, pattern, fraction, seed)
    walls["plan"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    if pattern == "raster":
        raster_full = simulate_raster(z, size, ctrl, truth, line_rate_Hz, controller, seed,
                                      timing.height_noise_m_rms, progress=progress,
                                      z_bandwidth_Hz=timing.z_bandwidth_Hz)
        scan = None
        recon_m = raster_full.image_m
        total = raster_full.time_s
        times = {k: 0.0 for k in STATES}
        times["scan"] = total
        times["total"] = total
    else:
        scan = simulate_scan(plan, z, ctrl, truth, timing, controller, seed, progress=progress)
        times = scan.times_s
        total = times["total"]
    walls["scan"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    recon_res = None
    if scan is not None:
        s = scan.samples
        if len(s["row"]) < 3:
            raise ValueError("the scan measured fewer than 3 samples: every target was lost")
        recon_res = reconstruct(s["height_m"], s["row"], s["col"], z.shape, method=recon,
                                return_info=True)
        recon_m = recon_res.image
    walls["reconstruct"] = time.perf_counter() - t0

    raster = None
    t0 = time.perf_counter()
    equal_rate = rows / total
    if equal_time_raster and pattern != "raster":
        raster = simulate_raster(z, size, ctrl, truth, equal_rate, controller, seed + 1,
                                 timing.height_noise_m_rms, progress=progress,
                                 z_bandwidth_Hz=timing.z_bandwidth_Hz)
    walls["raster"] = time.perf_counter() - t0

    full_raster_s = raster_time_s(rows, line_rate_Hz)
    q = image_metrics(z, recon_m)
    report = {
        "specimen": {"source": spec.source, "channel": spec.channel, "shape": [rows, cols],
                     "size_m": list(size), "pixel_size_m": [size[1] / rows, size[0] / cols],
                     "z_range_m": float(np.ptp(z)), "levelled": levelling},
        "sampling": {"pattern": pattern, "fraction_target": fraction if pattern != "raster" else 1.0,
                     "fraction": plan.fraction, "n_targets": plan.n_targets,
                     "n_samples": int(len(scan.samples["row"])) if scan is not None else rows * cols,
                     "ordering": plan.ordering, "travel_m": plan.travel_m,
                     "mupath_length_px": int(plan.segments[:, 2].max()) if plan.n_targets else 0},
        "times_s": dict(times),
        "time_shares": {k: times[k] / total for k in STATES} if total > 0 else {},
        "line_rate_Hz": line_rate_Hz,
        "raster_time_s": full_raster_s,
        "speed_up": full_raster_s / total,
        "reconstruction": {"method": recon if pattern != "raster" else "raster (binned)", **q,
                           **({"choice": recon_res.summary()} if recon_res is not None
                              and recon == "auto" else {})},
        "equal_time_raster": None if raster is None else {
            "line_rate_Hz": equal_rate, "time_s": raster.time_s,
            "tracking_error_rms_m": raster.tracking_error_rms_m,
            "unfilled_fraction": raster.unfilled_fraction, **image_metrics(z, raster.image_m)},
        "controller": {"kind": controller, "horizon": ctrl.config.horizon, "gamma": ctrl.config.gamma,
                       "J_max": ctrl.config.J_max, "kappa": ctrl.kappa, "du_max_V": model.du_max_V,
                       **({} if scan is None else {k: scan.stats[k] for k in (
                           "constraint_active_fraction", "fgm_iterations_mean", "n_lost",
                           "move_time_median_s", "move_time_max_s")})},
        "lost_targets": [] if scan is None else scan.lost_targets.tolist(),
        "seed": seed,
        "versions": _versions(),
        "wall_time_s": {**walls, "total": time.perf_counter() - t_wall},
    }
    if scan is None:   # a raster run: record its own trajectory as the "scan"
        from .sim.scan import ScanResult

        traj = raster_full.trajectory
        n = len(traj["t_s"])
        traj = {**traj, "u_V": np.zeros((n, 2)), "du_V": np.zeros((n, 2)), "dhat_V": np.zeros((n, 2)),
                "active": np.zeros((n, 2), bool)}
        empty = {k: np.zeros(0) for k in ("row", "col", "true_row", "true_col", "planned_row",
                                           "planned_col", "height_m", "t_s", "target")}
        scan = ScanResult(empty, times, np.zeros(0, np.int64), np.zeros(0), traj, {"n_lost": 0})
    return ImagingRun(z, size, plan, scan, recon_m, raster, report, model.du_max_V, model.sensor_m_per_V)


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
        f"{r['sampling']['n_targets']} targets, {r['sampling']['n_samples']} samples",
        f"- ordering {r['sampling']['ordering']}, travel {r['sampling']['travel_m'] * 1e6:.1f} µm",
        "",
        "## Time",
        "| state | seconds | share |",
        "|---|---|---|",
    ]
    for k in STATES:
        lines.append(f"| {k} | {t[k]:.3f} | {r['time_shares'].get(k, 0):.1%} |")
    lines += [f"| **total** | **{t['total']:.3f}** | |", "",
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




def write_outputs(run: ImagingRun, out_dir, rrd=True, rrd_path=None, force=False, spawn=False):
    """Write the run's files into ``out_dir``, whole or not at all.

    Everything is written into a temporary folder beside ``out_dir`` and renamed into
    place at the end; an existing ``out_dir`` is replaced only with ``force``.

    Returns
    -------
    dict
        Paths written, and a viewer message if ``spawn`` could not open one.
    """
    from .io.writers import write_gwy, write_npy, write_png
    from .sim.samples_csv import write_samples_csv

    out_dir = os.path.abspath(os.fspath(out_dir))
    if os.path.exists(out_dir) and not force:
        raise ValueError(f"output folder {out_dir} exists; use --force to replace it")
    if rrd_path is not None and os.path.exists(rrd_path) and not force:
        raise ValueError(f"{rrd_path} exists; use --force to replace it")
    parent = os.path.dirname(out_dir)
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".afmscan-", dir=parent)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    written = {}
    try:
        z = run.reconstruction_m
        dy = run.size_m[1] / z.shape[0]
        dx = run.size_m[0] / z.shape[1]
        p = os.path.join
        write_png(p(tmp, "reconstruction.png"), z, pixel_size_m=(dy, dx),
                  title=f"reconstruction ({run.report['reconstruction']['method']})")
        write_npy(p(tmp, "reconstruction.npy"), z)
        write_gwy(p(tmp, "reconstruction.gwy"), z, run.size_m[0], run.size_m[1], title="Height (reconstruction)")
        write_samples_csv(p(tmp, "samples.csv"), run.scan.samples)
        md = report_markdown(run.report)
        with open(p(tmp, "report.md"), "w") as fh:
            fh.write(md)
        viewer_msg = None
        if rrd:
            from .viz.rerun_recording import write_recording

            raster = None if run.raster is None else run.raster.image_m
            write_recording(p(tmp, "run.rrd"), run.specimen_z_m, run.plan, run.scan, z, md, raster,
                            run.du_max_V, run.sensor_m_per_V, recording_id=f"afmscan-seed{run.report['seed']}")
        report = {**run.report, "outputs": [f for f in OUTPUT_FILES if rrd or f != "run.rrd"]}
        with open(p(tmp, "report.json"), "w") as fh:
            json.dump(report, fh, indent=2, default=_json_default, allow_nan=False)
        if os.path.exists(out_dir):
            old = out_dir + ".old-" + os.path.basename(tmp)
            os.replace(out_dir, old)
            os.replace(tmp, out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for f in os.listdir(out_dir):
        written[f] = os.path.join(out_dir, f)
    if rrd and rrd_path is not None:
        shutil.copyfile(written["run.rrd"], rrd_path + ".part")
        os.replace(rrd_path + ".part", rrd_path)
        written["rrd"] = rrd_path
    if spawn and rrd:
        try:
            import rerun as rr

            rr.spawn()
            rr.log_file_from_path(written["run.rrd"])
        except Exception as exc:
            viewer_msg = f"could not open a viewer ({exc}); run 'rerun {written['run.rrd']}'"
    if viewer_msg:
        written["viewer"] = viewer_msg
    return written
