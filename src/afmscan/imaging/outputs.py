"""Writing an imaging run's files: one folder, whole or not at all."""

from __future__ import annotations

import json
import os

from .._shared.fileio import atomic_dir, atomic_open, check_output
from .._shared.jsonutil import json_default as _json_default
from .report import report_markdown
from .run import ImagingRun

__all__ = ["write_outputs", "check_outputs", "OUTPUT_FILES"]

OUTPUT_FILES = ("reconstruction.png", "reconstruction.npy", "reconstruction.gwy", "samples.csv",
                "report.json", "report.md", "run.rrd")


def check_outputs(out_dir, rrd_path=None, force=False):
    """Refuse output paths that cannot be written, before the run starts.

    Raises
    ------
    InputError
        (``OutputExistsError`` for an existing folder or file without ``force``.)
    """
    out_dir = os.path.abspath(os.fspath(out_dir))
    parent = os.path.dirname(out_dir)
    if not os.path.isdir(parent):
        os.makedirs(parent, exist_ok=True)
    check_output(out_dir, overwrite=force, kind="folder", name="--out")
    if rrd_path is not None:
        check_output(rrd_path, overwrite=force, name="--rrd")
    return out_dir


def _panel_notes(report):
    """What the recording's image panels say beside their names: the method and the quality."""
    rc = report["reconstruction"]
    notes = {"reconstruction": f"{rc['method']}, PSNR {rc['psnr_db']:.1f} dB"}
    et = report.get("equal_time_raster")
    if et:
        notes["raster"] = f"PSNR {et['psnr_db']:.1f} dB"
    return notes


def write_outputs(run: ImagingRun, out_dir, rrd=True, rrd_path=None, force=False, spawn=False):
    """Write the run's files into ``out_dir``, whole or not at all.

    Everything is written into a temporary folder beside ``out_dir`` and renamed into
    place at the end (:func:`afmscan._shared.fileio.atomic_dir`); an existing ``out_dir``
    is replaced only with ``force``.

    Returns
    -------
    dict
        Paths written, and a viewer message if ``spawn`` could not open one.
    """
    from ..io.samples import write_samples_csv
    from ..io.writers import write_gwy, write_npy, write_png

    out_dir = check_outputs(out_dir, rrd_path, force)
    written = {}
    viewer_msg = None
    with atomic_dir(out_dir, overwrite=force) as tmp:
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
        with atomic_open(p(tmp, "report.md"), "w") as fh:
            fh.write(md)
        if rrd:
            from ..viz.rerun_recording import write_recording

            from ..sim.scan import STATES

            raster = None if run.raster is None else run.raster.image_m
            write_recording(p(tmp, "run.rrd"), run.specimen_z_m, run.plan, run.scan, z, md, raster,
                            run.du_max_V, run.sensor_m_per_V, recording_id=f"afmscan-seed{run.report['seed']}",
                            state_names=STATES, titles=_panel_notes(run.report))
        report = {**run.report, "outputs": [f for f in OUTPUT_FILES if rrd or f != "run.rrd"]}
        with atomic_open(p(tmp, "report.json"), "w") as fh:
            json.dump(report, fh, indent=2, default=_json_default, allow_nan=False)
    for f in os.listdir(out_dir):
        written[f] = os.path.join(out_dir, f)
    if rrd and rrd_path is not None:
        with open(written["run.rrd"], "rb") as src, atomic_open(rrd_path, "wb", overwrite=force) as dst:
            while chunk := src.read(1 << 20):
                dst.write(chunk)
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
