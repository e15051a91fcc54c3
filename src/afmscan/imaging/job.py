"""``afmscan image`` as one library call: check the outputs, read the specimen, run, write."""

from __future__ import annotations

import os
import time

from .._shared.errors import InputError
from .._shared.validate import check_fraction
from .outputs import check_outputs, write_outputs
from .warmup import compile_recon_kernels, start_warmup, stop_warmup
from .run import image_specimen
from .._shared.fileio import default_output_dir
from ..io.read import read_specimen
from ..plan.planner import PATTERNS
from ..recon.api import DEFAULT_METHOD, get_method
from ..sim.instrument import load_instrument
from ..viz.rerun_server import check_port

__all__ = ["image_file", "default_out_dir"]


def default_out_dir(specimen_path):
    """``afmscan-out/<specimen file name without extension>``."""
    stem = os.path.splitext(os.path.basename(os.fspath(specimen_path)))[0] or "specimen"
    return default_output_dir(stem)


def image_file(specimen_path, out_dir=None, *, size_m=None, z_range_m=None, pattern="mupath", fraction=0.1,
               controller="mpc", recon=None, line_rate_Hz=1.0, frame_time_s=None, seed=0, shape=None, model=None,
               equal_time_raster=True, levelling="plane", rrd=True, rrd_path=None, force=False, spawn=False,
               progress=False, channel=None, view=False, view_port=None, mpc=None, adaptive=None, feed=None,
               instrument=None, path_reference="auto", early_warmup=None, path_offsets=False):
    """Image the specimen in a file and write the run's folder.

    Every argument is checked, and every output path, before the specimen is read or
    anything is simulated; see :func:`afmscan.imaging.image_specimen` for the run itself
    and :func:`afmscan.imaging.write_outputs` for the files.

    Parameters
    ----------
    specimen_path : str
        A height map in any format :func:`afmscan.io.specimen.read_specimen` reads.
    out_dir : str, optional
        Default :func:`default_out_dir`.
    size_m, z_range_m : float, optional
        For files without a physical size / height unit (PNG, TIFF, NPY).
    channel : str, optional
        Channel of the file (default: its height channel).
    recon : str, optional
        Reconstruction method (default: the library's).
    adaptive : AdaptiveConfig, optional
        Options of ``pattern="adaptive"`` (see :func:`afmscan.imaging.image_specimen`).
    view, view_port :
        The caller will show the recording in the web viewer afterwards
        (:func:`afmscan.viz.rerun_server.view_recording`): checked here, before the run, that
        a recording is written and that the port is free.
    mpc : MPCConfig, optional
        The controller's tuning (default: the library's default tuning).
    feed : ReferenceFeed, optional
        Preview and lead of the references known ahead (default: neither).
    instrument : str or Instrument, optional
        The instrument profile (default ``npxy100a-2019``; :mod:`afmscan.sim.instrument`).
    path_reference : {"auto", "max", "none"}
        Per-path referencing of the samples (:func:`afmscan.imaging.image_specimen`).
    path_offsets : bool
        Estimate and remove per-path offsets and slopes first (:func:`afmscan.imaging.image_specimen`).
    early_warmup : Warmup, optional
        A child already compiling the scan's kernels
        (:func:`afmscan.imaging.warmup.start_early_scan_warmup`, started by the command line before
        its imports): this process then compiles the reconstruction's kernels itself while it
        waits for the child, instead of starting a second child.

    Returns
    -------
    run : ImagingRun
    written : dict
        Paths written.
    out_dir : str
        The absolute output folder.
    """
    if out_dir is not None and not str(out_dir).strip():
        raise InputError("--out is empty; give a folder name (or leave --out out for afmscan-out/<name>/)")

    recon = recon or DEFAULT_METHOD
    get_method(recon)                                   # fail early on a bad name
    instrument = load_instrument(instrument)
    if pattern not in PATTERNS:
        raise InputError(f"unknown pattern {pattern!r}; use one of {', '.join(PATTERNS)}")
    if pattern != "raster":
        check_fraction(fraction, "--fraction")
    if adaptive is not None and pattern != "adaptive":
        raise InputError(f"--first-round, --round-size and --no-pipeline apply to --pattern adaptive, not {pattern!r}")
    if view_port is not None and not view:
        raise InputError("--view-port applies with --view (the web viewer after the run)")
    if view:
        if not rrd:
            raise InputError("--view shows the Rerun recording: drop --no-rrd")
        check_port(view_port, "--view-port")
    out_dir = check_outputs(out_dir or default_out_dir(specimen_path), rrd_path, force)
    # A first run compiles the reconstruction's kernels in a second process while this one
    # compiles and runs the scan. Only those: the child starts after this process's imports and
    # needs as long for its own, so it reaches the ordering and closed-loop kernels no sooner
    # than the job does (measured: no gain, docs/performance.md).
    warm = None
    if early_warmup is None and pattern != "raster":
        warm = start_warmup(recon, ("recon",))

    def ready(stage):
        if warm is not None:
            return warm.wait(stage)
        if early_warmup is not None and stage == "scan" and "scan" not in early_warmup.done:
            if pattern != "raster":        # the wait's idle time: the reconstruction's kernels, here
                compile_recon_kernels(recon)
            return early_warmup.wait("scan")
        return True

    try:
        t0 = time.perf_counter()
        spec = read_specimen(specimen_path, size_m=size_m, z_range_m=z_range_m, channel=channel)
        t_read = time.perf_counter() - t0
        run = image_specimen(spec, pattern, fraction, controller, recon, line_rate_Hz, seed, shape, model,
                             mpc=mpc, equal_time_raster=equal_time_raster, levelling=levelling,
                             progress=progress, frame_time_s=frame_time_s, adaptive=adaptive, feed=feed,
                             kernels_ready=ready, instrument=instrument, path_reference=path_reference,
                             path_offsets=path_offsets)
    finally:
        stop_warmup(warm)          # done by now, or redundant
        stop_warmup(early_warmup)
    run.report["first_run_warmup"] = list((warm or early_warmup).stages) if (warm or early_warmup) else []
    run.report["wall_time_s"]["read"] = t_read
    t0 = time.perf_counter()
    written = write_outputs(run, out_dir, rrd=rrd, rrd_path=rrd_path, force=force, spawn=spawn)
    run.report["wall_time_s"]["write"] = time.perf_counter() - t0      # after report.json was written
    return run, written, out_dir
