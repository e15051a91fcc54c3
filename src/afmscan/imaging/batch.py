"""``afmscan image FILES... --out DIR``: one run folder per file and one summary table.

Policy for a bad file among several: every file is read and every setting and output path
checked (for every file) before the first run; the first problem stops the batch with one
line naming the file (exit 2), nothing written. A run that still fails later (rare: a plan
that cannot be laid out) is recorded in the summary as failed with its one-line reason, the
other files go on, and the command exits 1 at the end.
"""

from __future__ import annotations

import csv
import io
import os
import time
from dataclasses import dataclass

from .._shared.budget import check_budget
from .._shared.errors import InputError
from .._shared.fileio import atomic_open, check_output
from .job import check_image_job, config_file_record, default_out_dir, image_file
from .run import check_run
from .run_budget import run_seconds
from ..io.read import read_specimen

__all__ = ["BatchItem", "plan_batch", "run_batch", "batch_row", "summary_markdown", "summary_csv",
           "SUMMARY_FILES", "SUMMARY_COLUMNS"]

#: The batch's own files in DIR, beside the run folders.
SUMMARY_FILES = ("summary.csv", "summary.md")

#: The summary table's columns: (key, header). Scores say what they are scored against.
SUMMARY_COLUMNS = (
    ("file", "file"), ("size_um", "size (um)"), ("px", "px"), ("pattern", "pattern"), ("method", "method"),
    ("time_s", "scan time (s)"), ("speed_up", "speed-up vs 1 raster"),
    ("recon_psnr_db", "recon PSNR vs specimen (dB)"), ("recon_ssim", "recon SSIM vs specimen"),
    ("raster_psnr_db", "equal-time raster PSNR vs specimen (dB)"), ("raster_ssim", "equal-time raster SSIM vs specimen"),
    ("inst_recon_psnr_db", "recon PSNR vs instrument ref (dB)"),
    ("inst_raster_psnr_db", "equal-time raster PSNR vs instrument ref (dB)"),
    ("wall_s", "wall (s)"), ("run_dir", "run folder"), ("status", "status"))


@dataclass(frozen=True)
class BatchItem:
    """One file of a batch: its path, the specimen read from it and its run folder."""

    path: str
    specimen: object
    run_dir: str


def _folder_names(paths):
    """A run folder name per file: its stem, or stem-extension where two stems collide."""
    stems = [os.path.splitext(os.path.basename(os.fspath(p)))[0] or "specimen" for p in paths]
    names = []
    for p, s in zip(paths, stems):
        ext = os.path.splitext(os.fspath(p))[1].lstrip(".").lower()
        names.append(f"{s}-{ext}" if stems.count(s) > 1 and ext else s)
    seen = {}
    for p, n in zip(paths, names):
        if n in seen:
            raise InputError(f"{p} and {seen[n]} would both write DIR/{n}/: rename one, or image them in two batches")
        seen[n] = p
    return names


def plan_batch(paths, out_dir=None, config=None, *, size_m=None, z_range_m=None, channel=None, model=None,
               rrd=True, force=False, **changes):
    """Check every file, setting and output of a batch before any run; read every file.

    Parameters
    ----------
    paths : sequence of str
        The height maps (any format :func:`afmscan.io.read.read_specimen` reads).
    out_dir : str, optional
        DIR: the run folders are ``DIR/<file name>/``, the table ``DIR/summary.csv`` and
        ``DIR/summary.md`` (default ``afmscan-out/``, so each run folder is where a single
        ``afmscan image FILE`` would write it).
    config : ImageConfig, optional
    size_m, z_range_m, channel :
        As for :func:`afmscan.imaging.image_file`, for every file (a size is used only by files
        that have none).

    Returns
    -------
    config : ImageConfig
    items : list of BatchItem
    out_dir : str

    Raises
    ------
    InputError
        The first problem, one line starting with the file it concerns.
    """
    paths = [os.fspath(p) for p in paths]
    if not paths:
        raise InputError("no specimen file given")
    if len(set(map(os.path.abspath, paths))) != len(paths):
        raise InputError("a file is named twice: each file once")
    if out_dir is not None and not str(out_dir).strip():
        raise InputError("--out is empty; give a folder name (or leave --out out for afmscan-out/)")
    out_dir = os.path.abspath(out_dir if out_dir is not None else os.path.dirname(default_out_dir("x")))
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise InputError(f"--out {out_dir} is a file: a batch writes a folder")
    names = _folder_names(paths)
    cfg = None
    dirs = []
    for p, n in zip(paths, names):
        try:
            cfg, d = check_image_job(config, out_dir=os.path.join(out_dir, n), rrd=rrd, force=force, **changes)
        except InputError as exc:
            raise InputError(f"{p}: {exc}") from None
        dirs.append(d)
    for f in SUMMARY_FILES:
        check_output(os.path.join(out_dir, f), overwrite=force, name="--out", parents=True)
    items = []
    held = 0
    seconds = 0.0
    for p, d in zip(paths, dirs):
        try:
            spec = read_specimen(p, size_m=size_m, z_range_m=z_range_m, channel=channel)
            check_run(spec, cfg, model)
        except (InputError, OSError, ValueError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise InputError(f"{p}: {msg}") from None
        # every file is held from here to its run: together they are bounded by the budget
        # (each read alone already is), checked before the next file is read; the runs follow
        # one another, so their times add up, each estimated as its stages will check it
        held += int(spec.z_m.nbytes)
        try:
            seconds += run_seconds(spec, cfg, model)
        except (InputError, ValueError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise InputError(f"{p}: {msg}") from None
        check_budget(held, 0, f"{p}: the batch's {len(items) + 1} specimens held before the first run")
        check_budget(0, seconds, f"{p}: the batch's {len(items) + 1} runs so far, one after another,")
        items.append(BatchItem(p, spec, d))
    return cfg, items, out_dir


def batch_row(item, run=None, error=None, wall_s=None):
    """The summary row of one file (``run`` its ImagingRun, or ``error`` why it failed)."""
    sp = item.specimen
    row = {"file": os.path.basename(item.path), "size_um": f"{sp.x_size_m * 1e6:.3g} x {sp.y_size_m * 1e6:.3g}",
           "px": f"{sp.z_m.shape[1]}x{sp.z_m.shape[0]}", "run_dir": item.run_dir, "wall_s": wall_s,
           "status": "ok" if error is None else f"failed: {error}"}
    if run is None:
        return row
    r = run.report
    rc, et, ai = r["reconstruction"], r.get("equal_time_raster"), r.get("as_instrument") or {}
    row.update({"pattern": f"{r['sampling']['pattern']} {r['sampling']['fraction']:.1%}", "method": rc["method"],
                "time_s": r["times_s"]["total"], "speed_up": r["speed_up"], "recon_psnr_db": rc["psnr_db"],
                "recon_ssim": rc["ssim"], "raster_psnr_db": et and et["psnr_db"], "raster_ssim": et and et["ssim"],
                "inst_recon_psnr_db": (ai.get("reconstruction") or {}).get("psnr_db"),
                "inst_raster_psnr_db": (ai.get("equal_time_raster") or {}).get("psnr_db")})
    return row


def _fmt(key, v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.3f}" if "ssim" in key else f"{v:.2f}" if "db" in key or key.endswith("_s") else f"{v:.3g}"
    return str(v)


def summary_markdown(rows, out_dir=None):
    """The batch's table as Markdown (paths relative to ``out_dir``).

    Examples
    --------
    >>> print(summary_markdown([{"file": "a.npy", "recon_psnr_db": 20.0, "status": "ok"}]).splitlines()[2])
    | a.npy |  |  |  |  |  |  | 20.00 |  |  |  |  |  |  |  | ok |
    """
    cols = SUMMARY_COLUMNS
    lines = ["| " + " | ".join(h for _, h in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        vals = []
        for k, _ in cols:
            v = r.get(k)
            if k == "run_dir" and v and out_dir:
                v = os.path.relpath(v, out_dir) + "/"
            vals.append(_fmt(k, v))
        lines.append("| " + " | ".join(vals) + " |")
    note = ("\n'vs specimen': against the levelled specimen itself (what no instrument can measure); "
            "'vs instrument ref': against the instrument's simulated 1 Hz reference raster, the seed authors' "
            "protocol; the equal-time raster takes as long as the sub-sampled scan.\n")
    return "\n".join(lines) + "\n" + note


def summary_csv(rows):
    """The batch's table as CSV text (one header row of :data:`SUMMARY_COLUMNS`' headers)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([h for _, h in SUMMARY_COLUMNS])
    for r in rows:
        w.writerow(["" if r.get(k) is None else r.get(k) for k, _ in SUMMARY_COLUMNS])
    return buf.getvalue()


def run_batch(cfg, items, out_dir, *, model=None, rrd=True, force=False, progress=False, config_file=None,
              on_done=None):
    """Image every planned file (:func:`plan_batch`) and write ``DIR/summary.csv`` and ``.md``.

    ``on_done(item, run, written, error)`` is called after each file (the command prints its
    summary there). Returns the summary rows and the paths of the two summary files.
    """
    if config_file is not None:
        config_file_record(config_file)                # readable before the first run
    rows = []
    for item in items:
        t0 = time.perf_counter()
        run = written = err = None
        try:
            run, written, _ = image_file(item.path, item.run_dir, cfg, specimen=item.specimen, model=model, rrd=rrd,
                                         force=force, progress=progress, config_file=config_file)
        except InputError as exc:
            err = str(exc).splitlines()[0]
        rows.append(batch_row(item, run, err, time.perf_counter() - t0))
        if on_done is not None:
            on_done(item, run, written, err)
    files = {}
    os.makedirs(out_dir, exist_ok=True)
    for name, text in (("summary.csv", summary_csv(rows)), ("summary.md", summary_markdown(rows, out_dir))):
        files[name] = os.path.join(out_dir, name)
        with atomic_open(files[name], "w", overwrite=force) as fh:
            fh.write(text)
    return rows, files
