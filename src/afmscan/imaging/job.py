"""``afmscan image`` as one library call: check the outputs, read the specimen, run, write."""

from __future__ import annotations

import hashlib
import os
import time
import tomllib
from dataclasses import replace

from .._shared.errors import InputError
from .config import ImageConfig
from .outputs import check_outputs, write_outputs
from .warmup import compile_recon_kernels, start_warmup, stop_warmup
from .run import image_specimen
from .._shared.fileio import default_output_dir
from ..io.read import read_specimen
from ..sim.instrument import load_instrument
from ..viz.rerun_server import check_port

__all__ = ["image_file", "default_out_dir", "check_image_job", "config_file_record", "CONFIG_COPY", "MAX_CONFIG_BYTES"]

#: The name a run's ``--config`` file is copied to in its folder.
CONFIG_COPY = "config.toml"


def default_out_dir(specimen_path):
    """``afmscan-out/<specimen file name without extension>``."""
    stem = os.path.splitext(os.path.basename(os.fspath(specimen_path)))[0] or "specimen"
    return default_output_dir(stem)


def check_image_job(config=None, *, out_dir, rrd=True, rrd_path=None, force=False, view=False, view_port=None,
                    **changes):
    """Check the settings and the run folder of one ``afmscan image`` job, before any file is read.

    Returns
    -------
    config : ImageConfig
        The checked settings (``changes`` applied, the instrument loaded).
    out_dir : str
        The absolute output folder.
    """
    if out_dir is not None and not str(out_dir).strip():
        raise InputError("--out is empty; give a folder name (or leave --out out for afmscan-out/<name>/)")
    cfg = ImageConfig.from_changes(config, **changes).check()
    cfg = replace(cfg, instrument=load_instrument(cfg.instrument))
    if view_port is not None and not view:
        raise InputError("--view-port applies with --view (the web viewer after the run)")
    if view:
        if not rrd:
            raise InputError("--view shows the Rerun recording: drop --no-rrd")
        check_port(view_port, "--view-port")
    return cfg, check_outputs(out_dir, rrd_path, force)


#: The largest ``--config`` file read (a settings file is a few hundred bytes).
MAX_CONFIG_BYTES = 1 << 20


def config_file_record(path):
    """What a run records of its ``--config`` file: name, SHA-256, text and the settings read.

    The one reader of a ``--config`` file (the CLI's option takes its settings from here): at most
    :data:`MAX_CONFIG_BYTES`, UTF-8 TOML.

    Returns
    -------
    record : dict
        For ``report.json``'s ``config_file``.
    data : bytes
        The file's bytes, copied into the run folder as ``config.toml``.

    Raises
    ------
    InputError
        The file cannot be read, is larger than :data:`MAX_CONFIG_BYTES`, or is not UTF-8 TOML.
    """
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None
    if len(data) > MAX_CONFIG_BYTES:
        raise InputError(f"{path} is larger than {MAX_CONFIG_BYTES} bytes; a --config file is a short TOML file")
    try:
        text = data.decode("utf-8")
        settings = tomllib.loads(text)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{path} is not valid TOML: {exc}") from None
    return ({"path": os.path.abspath(os.fspath(path)), "copied_as": CONFIG_COPY,
             "sha256": hashlib.sha256(data).hexdigest(), "text": text, "settings": settings}, data)


def image_file(specimen_path, out_dir=None, config=None, *, size_m=None, z_range_m=None, channel=None, model=None,
               rrd=True, rrd_path=None, force=False, spawn=False, progress=False, view=False, view_port=None,
               early_warmup=None, config_file=None, specimen=None, **changes):
    """Image the specimen in a file and write the run's folder.

    Every argument is checked, and every output path, before the specimen is read or
    anything is simulated; see :func:`afmscan.imaging.image_specimen` for the run itself
    and :func:`afmscan.imaging.write_outputs` for the files.

    Parameters
    ----------
    specimen_path : str
        A height map in any format :func:`afmscan.io.read.read_specimen` reads.
    out_dir : str, optional
        Default :func:`default_out_dir`.
    config : ImageConfig, optional
        The run's settings (default: the library's; :class:`afmscan.imaging.config.ImageConfig`).
    size_m, z_range_m : float, optional
        For files without a physical size / height unit (PNG, TIFF, NPY).
    channel : str, optional
        Channel of the file (default: its height channel).
    model : StageModel, optional
        Default: the built-in NPXY100A.
    rrd, rrd_path, force, spawn :
        As :func:`afmscan.imaging.write_outputs`.
    view, view_port :
        The caller will show the recording in the web viewer afterwards
        (:func:`afmscan.viz.rerun_server.view_recording`): checked here, before the run, that
        a recording is written and that the port is free.
    early_warmup : Warmup, optional
        A child already compiling the scan's kernels
        (:func:`afmscan.imaging.warmup.start_early_scan_warmup`, started by the command line before
        its imports): this process then compiles the reconstruction's kernels itself while it
        waits for the child, instead of starting a second child.
    config_file : str, optional
        The ``--config`` TOML file the settings came from: copied into the run folder as
        ``config.toml`` and recorded in ``report.json`` (``config_file``).
    specimen : Specimen, optional
        ``specimen_path`` already read (a batch reads every file before the first run).
    **changes
        Fields of :class:`~afmscan.imaging.config.ImageConfig` replacing ``config``'s.

    Returns
    -------
    run : ImagingRun
    written : dict
        Paths written.
    out_dir : str
        The absolute output folder.
    """
    cfg, out_dir = check_image_job(config, out_dir=out_dir or default_out_dir(specimen_path), rrd=rrd,
                                   rrd_path=rrd_path, force=force, view=view, view_port=view_port, **changes)
    record = extra = None
    if config_file is not None:
        record, data = config_file_record(config_file)
        extra = {CONFIG_COPY: data}
    pattern, recon = cfg.pattern, cfg.method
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
        spec = specimen if specimen is not None else read_specimen(specimen_path, size_m=size_m, z_range_m=z_range_m,
                                                                   channel=channel)
        t_read = time.perf_counter() - t0
        run = image_specimen(spec, cfg, model=model, progress=progress, kernels_ready=ready)
    finally:
        stop_warmup(warm)          # done by now, or redundant
        stop_warmup(early_warmup)
    run.report["first_run_warmup"] = list((warm or early_warmup).stages) if (warm or early_warmup) else []
    run.report["wall_time_s"]["read"] = t_read
    if record is not None:
        run.report["config_file"] = record
    t0 = time.perf_counter()
    written = write_outputs(run, out_dir, rrd=rrd, rrd_path=rrd_path, force=force, spawn=spawn, extra_files=extra)
    run.report["wall_time_s"]["write"] = time.perf_counter() - t0      # after report.json was written
    return run, written, out_dir
