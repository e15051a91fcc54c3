"""Writing an imaging run's files: one folder, whole or not at all."""

from __future__ import annotations

import json
import os

import numpy as np

from .._shared.fileio import MANIFEST, atomic_dir, atomic_open, check_output
from .._shared.jsonutil import json_default as _json_default
from ..recon.uncertainty import UNCERTAINTY_CHANNEL, sampled_mask
from .report import report_markdown
from .run import ImagingRun
from .._shared.errors import InputError
# the writers by module: a test (or a caller) that replaces one of them is seen here
from ..io import samples, writers
from ..sim.scan import STATES
from ..viz.rerun_recording import write_recording
from ..viz.run_figure import plot_run_comparison
import shutil

__all__ = ["write_outputs", "check_outputs", "gwy_channels", "OUTPUT_FILES", "UNCERTAINTY_FILES", "UNCERTAINTY_CHANNEL",
           "GWY_CHANNELS"]

OUTPUT_FILES = ("reconstruction.png", "comparison.png", "reconstruction.npy", "reconstruction.gwy", "samples.csv",
                "samples.xyz", "samples.gxyzf", "report.json", "report.md", "run.rrd")

#: Written beside them when the reconstruction gives a per-pixel uncertainty (``--recon gmrf``).
UNCERTAINTY_FILES = ("uncertainty.npy", "uncertainty.png")

#: Free space an output folder needs before a run starts (the smallest run's files, with room to spare).
MIN_FREE_BYTES = 32 << 20


def _free_bytes(folder):
    while folder and not os.path.isdir(folder) and os.path.dirname(folder) != folder:
        folder = os.path.dirname(folder)      # the folders are made at write time: ask the nearest one there
    try:
        return shutil.disk_usage(folder).free
    except OSError:
        return None


def _check_free(folder, need, what):
    free = _free_bytes(folder)
    if free is not None and free < need:
        raise InputError(f"{what}: {free / 2**20:.1f} MiB free on its file system, the outputs need about "
                         f"{need / 2**20:.0f} MiB; free some space or choose another --out")


def estimate_output_bytes(run):
    """Bytes the files of ``run`` take (an upper estimate: images, samples as text, the recording)."""
    px = int(run.reconstruction_m.size)
    n = len(run.scan.samples["row"])
    traj = len(run.scan.trajectory.get("t_s", ())) if isinstance(run.scan.trajectory, dict) else 0
    rounds = getattr(run.plan, "rounds", None) or {}
    n_est = sum(e is not None for e in rounds.get("estimates") or ())
    unc = 0 if getattr(run, "uncertainty_m", None) is None else 4 * 8 * px     # its .npy, .gwy channel, panel
    return (7 * 8 * px + unc    # .npy, .gwy (4 channels), the recording's images (float32 x 3)
            + 4 * px * n_est    # an adaptive run's intermediate estimates in the recording
            + (1 << 20)         # the PNG figure, report.md/.json
            + n * (160 + 60 + 24)   # samples.csv and samples.xyz as text, samples.gxyzf (3 float64)
            + traj * 120        # the recording's time series
            + (4 << 20))


def check_outputs(out_dir, rrd_path=None, force=False):
    """Refuse output paths that cannot be written, before the run starts.

    Raises
    ------
    InputError
        (``OutputExistsError`` for an existing folder or file without ``force``.)
    """
    check_output(out_dir, overwrite=force, kind="folder", name="--out", parents=True)
    out_dir = os.path.abspath(os.fspath(out_dir))
    parent = os.path.dirname(out_dir)
    _check_free(parent, MIN_FREE_BYTES, f"--out {out_dir}")
    if rrd_path is not None:
        check_output(rrd_path, overwrite=force, name="--rrd")
    return out_dir


#: The channels of ``reconstruction.gwy``, in this order (the ones a run has): heights in metres,
#: the mask 1 where a sample was measured, 0 elsewhere (unitless).
GWY_CHANNELS = {"reconstruction": "Height (reconstruction)", "raster": "Height (equal-time raster)",
                "specimen": "Height (specimen, levelled)", "mask": "Sample mask (1 = measured pixel)",
                "uncertainty": UNCERTAINTY_CHANNEL}


def gwy_channels(run):
    """The channels of ``reconstruction.gwy`` after the reconstruction: ``[(title, values[, unit]), ...]``.

    The equal-time raster (when the run has one), the specimen on the scan grid (when known),
    the sample mask (which pixels hold a measured sample), and the posterior std (``gmrf``).
    """
    z = run.reconstruction_m
    out = []
    if run.raster is not None:
        out.append((GWY_CHANNELS["raster"], run.raster.image_m))
    if run.specimen_z_m is not None:
        out.append((GWY_CHANNELS["specimen"], run.specimen_z_m))
    s = run.scan.samples
    out.append((GWY_CHANNELS["mask"], sampled_mask(s["row"], s["col"], z.shape).astype(np.float64), ""))
    if run.uncertainty_m is not None:
        out.append((GWY_CHANNELS["uncertainty"], run.uncertainty_m))
    return out


def _panel_notes(report):
    """What the recording's image panels say beside their names: the method and the quality."""
    rc = report["reconstruction"]
    notes = {"reconstruction": f"{rc['method'].split(' (')[0]} · PSNR {rc['psnr_db']:.1f} dB"}
    et = report.get("equal_time_raster")
    if et:
        notes["raster"] = f"PSNR {et['psnr_db']:.1f} dB"
    un = report.get("uncertainty") or {}
    if un.get("available"):
        cal = un["calibration"]
        notes["uncertainty"] = f"{cal['within_1sigma']:.0%} in ±1σ"
    ad = report.get("adaptive")
    if ad:
        notes["estimate"] = ad["estimate"].split()[0]            # its method (the report has the rest)
    return notes


def _comparison_titles(report):
    """The comparison figure's panel titles: what each image is and how it scores against the specimen."""
    rc, et = report["reconstruction"], report.get("equal_time_raster")
    sp = report.get("specimen") or {}
    titles = {"specimen": f"specimen ({os.path.basename(str(sp.get('source', '')))})\nscores are against it",
              "reconstruction": f"reconstruction ({rc['method']})\nPSNR {rc['psnr_db']:.2f} dB, SSIM {rc['ssim']:.3f}",
              "error": "|reconstruction - specimen|\n(means removed, same nm per colour)"}
    un = report.get("uncertainty") or {}
    if un.get("available"):
        cal = un["calibration"]
        titles["uncertainty"] = (f"uncertainty σ ({un['method']})\n{cal['within_1sigma']:.0%} of the true errors "
                                 f"within ±1σ")
    if et:
        titles["raster"] = (f"raster of the same time ({et['line_rate_Hz']:.2f} Hz)\nPSNR {et['psnr_db']:.2f} dB, "
                            f"SSIM {et['ssim']:.3f}")
    return titles


def write_outputs(run: ImagingRun, out_dir, rrd=True, rrd_path=None, force=False, spawn=False, extra_files=None):
    """Write the run's files into ``out_dir``, whole or not at all.

    Everything is written into a temporary folder beside ``out_dir`` and renamed into
    place at the end (:func:`afmscan._shared.fileio.atomic_dir`); an existing ``out_dir``
    is replaced only with ``force``.

    ``extra_files`` (name -> bytes) are written into the folder with the rest (a run's
    ``--config`` file as ``config.toml``).

    Returns
    -------
    dict
        Paths written, and a viewer message if ``spawn`` could not open one.
    """
    out_dir = check_outputs(out_dir, rrd_path, force)
    need = estimate_output_bytes(run)
    # the whole folder before a byte is written: a full disk is one line, not a half-written recording
    _check_free(os.path.dirname(out_dir), need * (2 if rrd and rrd_path is not None else 1), f"--out {out_dir}")
    written = {}
    viewer_msg = None
    with atomic_dir(out_dir, overwrite=force, parents=True) as tmp:
        z = run.reconstruction_m
        dy = run.size_m[1] / z.shape[0]
        dx = run.size_m[0] / z.shape[1]
        p = os.path.join
        writers.write_png(p(tmp, "reconstruction.png"), z, pixel_size_m=(dy, dx),
                  title=f"reconstruction ({run.report['reconstruction']['method']})")
        writers.write_npy(p(tmp, "reconstruction.npy"), z)
        sd = run.uncertainty_m
        writers.write_gwy(p(tmp, "reconstruction.gwy"), z, run.size_m[0], run.size_m[1],
                          title=GWY_CHANNELS["reconstruction"], channels=gwy_channels(run))
        if sd is not None:
            writers.write_npy(p(tmp, "uncertainty.npy"), sd)
            writers.write_png(p(tmp, "uncertainty.png"), sd, pixel_size_m=(dy, dx), cmap="viridis", zero_based=True,
                      title=f"uncertainty σ ({run.report['reconstruction']['method']})", zlabel="σ (nm)")
        samples.write_samples_csv(p(tmp, "samples.csv"), run.scan.samples)
        samples.write_samples_xyz(p(tmp, "samples.xyz"), run.scan.samples, (dy, dx))
        samples.write_samples_gxyzf(p(tmp, "samples.gxyzf"), run.scan.samples, (dy, dx), grid=z.shape)

        raster = None if run.raster is None else run.raster.image_m
        plot_run_comparison(p(tmp, "comparison.png"), run.specimen_z_m, z, run.size_m, raster,
                            _comparison_titles(run.report), uncertainty_m=sd)
        md = report_markdown(run.report)
        with atomic_open(p(tmp, "report.md"), "w") as fh:
            fh.write(md)
        if rrd:
            write_recording(p(tmp, "run.rrd"), run.specimen_z_m, run.plan, run.scan, z, md, raster,
                            run.du_max_V, run.sensor_m_per_V, recording_id=f"afmscan-seed{run.report['seed']}",
                            state_names=STATES, titles=_panel_notes(run.report), uncertainty_m=sd)
        for name, data in (extra_files or {}).items():
            with atomic_open(p(tmp, name), "wb") as fh:
                fh.write(data)
        files = OUTPUT_FILES + (UNCERTAINTY_FILES if sd is not None else ()) + tuple(extra_files or ())
        report = {**run.report, "outputs": [f for f in files if rrd or f != "run.rrd"]}
        with atomic_open(p(tmp, "report.json"), "w") as fh:
            json.dump(report, fh, indent=2, default=_json_default, allow_nan=False)
    for f in os.listdir(out_dir):
        if f != MANIFEST:
            written[f] = os.path.join(out_dir, f)
    if rrd and rrd_path is not None:
        with open(written["run.rrd"], "rb") as src, atomic_open(rrd_path, "wb", overwrite=force) as dst:
            while chunk := src.read(1 << 20):
                dst.write(chunk)
        written["rrd"] = rrd_path
    if spawn and rrd:
        try:
            import rerun as rr  # rerun-sdk's viewer: only for --spawn

            rr.spawn()
            rr.log_file_from_path(written["run.rrd"])
        except Exception as exc:
            viewer_msg = f"could not open a viewer ({exc}); run 'rerun {written['run.rrd']}'"
    if viewer_msg:
        written["viewer"] = viewer_msg
    return written
