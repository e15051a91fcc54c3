"""``afmscan image``: the main job (plan, scan on the stage, reconstruct, compare, write)."""

from __future__ import annotations

import os

import click

from ._app import main, print_json
from ..io.level import LEVELLING
from .._shared.errors import InputError
from .view_cmd import serve
from .options import (PATTERN_CHOICES, adaptive_config, adaptive_options, config_option, feed_config, feed_options,
                      frequency, input_path, instrument_option, length, load_stage, model_option, mpc_config,
                      mpc_options, output_path, shape, time)


@main.command("image")
@click.argument("specimens", nargs=-1, required=True, type=input_path(dir_okay=False), metavar="SPECIMEN...")
@config_option
@click.option("--size", default=None, callback=length,
              help="Image width where the file has no physical size (PNG/TIFF/NPY; default 5um).")
@click.option("--z-range", default=None, callback=length,
              help="Height range of an 8/16-bit PNG/TIFF (default 100nm).")
@click.option("--channel", default=None,
              help="Channel of the file to image (default: its height channel; 'afmscan info FILE' lists them).")
@click.option("--pattern", type=click.Choice(PATTERN_CHOICES), default=None,
              help="Target pattern (random, mupath, lines, raster, adaptive: μ-paths chosen round by round from the "
                   "data, docs/adaptive.md) or continuous path (spiral, square-spiral, lissajous, rosette, cycloid, "
                   "zigzag, rotated-lines); see docs/patterns.md. Default mupath.")
@click.option("--fraction", type=float, default=None,
              help="Share of the grid's pixels the pattern visits (default 0.1).")
@adaptive_options
@click.option("--controller", type=click.Choice(["mpc", "linear"]), default=None, help="Stage controller (default mpc).")
@mpc_options
@feed_options
@click.option("--recon", default=None, help="Reconstruction method (default auto: chosen per scan from held-out "
                                             "samples; see 'afmscan reconstruct --help').")
@click.option("--line-rate", default=None, callback=frequency,
              help="Raster line rate: sets the scan speed (tip speed 2 x width x rate) and the reference raster time "
                   "(default 1Hz).")
@click.option("--frame-time", default=None, callback=time,
              help="Duration of a continuous path (or raster frame) instead of --line-rate.")
@click.option("--shape", "grid", default=None, callback=shape,
              help="Simulate on this pixel grid (default: the file's).")
@click.option("--level", "levelling", type=click.Choice(list(LEVELLING)), default=None,
              help="Levelling before the scan (default plane); plane+rows adds Gwyddion's median-of-rows "
                   "alignment for raw data with line offsets (it distorts 50 %-duty gratings); "
                   "mean removes the mean only; none keeps the heights as read.")
@click.option("--seed", type=click.IntRange(min=0), default=None, help="Random seed (default 0).")
@model_option
@instrument_option
@click.option("--path-reference", type=click.Choice(["auto", "max", "none"]), default=None,
              help="Reference each μ-path's samples to its own maximum after a creep detrend before the "
                   "reconstruction (the seed authors' processing); default auto: for path patterns on an "
                   "instrument with drift or per-path errors.")
@click.option("--path-offsets", is_flag=True,
              help="Estimate a height offset and slope per μ-path from neighbouring paths and remove them before "
                   "the reconstruction (afmscan.recon.path_offsets; after --path-reference).")
@click.option("--no-path-drift", is_flag=True,
              help="Keep a continuous path's z drift in its samples (by default it is estimated from where the "
                   "path passes close to itself and removed when held-out chunks of the path confirm it; "
                   "afmscan.recon.path_drift).")
@click.option("--uncertainty", is_flag=True,
              help="A σ map for reconstructions without their own (all but --recon gmrf): gmrf's posterior std as "
                   "the shape, calibrated on the method's held-out μ-paths (about a GMRF fit and a second "
                   "reconstruction).")
@click.option("--out", "out_dir", type=output_path(file_okay=False), default=None,
              help="Output folder (default afmscan-out/<specimen name>/); with several files DIR holds one folder "
                   "per file and summary.csv/.md (default afmscan-out/).")
@click.option("--rrd", "rrd_path", type=output_path(dir_okay=False), default=None,
              help="Also copy the Rerun recording here (it is always written as OUT/run.rrd; one file only).")
@click.option("--no-rrd", is_flag=True, help="Do not write a Rerun recording.")
@click.option("--spawn", is_flag=True, help="Open the native Rerun viewer (needs a display; one file only).")
@click.option("--view", is_flag=True, help="After the run, serve the recording to the Rerun web viewer on 127.0.0.1 "
                                           "(as 'afmscan view OUT'); Ctrl-C stops it (one file only).")
@click.option("--view-port", type=click.IntRange(0, 65535), default=None,
              help="Port of the web viewer's page (with --view; default 9090, or a free one if it is taken; "
                   "0: any free one).")
@click.option("--no-browser", is_flag=True, help="With --view: only print the URL.")
@click.option("--no-raster", is_flag=True, help="Skip the equal-time raster.")
@click.option("--force", is_flag=True, help="Replace an existing output folder.")
@click.option("--progress/--no-progress", default=True, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON (several files: the summary rows).")
def image_cmd(specimens, config_file, size, z_range, channel, pattern, fraction, first_round, round_size, no_pipeline,
              controller, tuning, horizon, weighting, gamma, j_max, preview, lead, recon, line_rate, frame_time, grid,
              levelling, seed, model_path, instrument, path_reference, path_offsets, no_path_drift, uncertainty,
              out_dir, rrd_path, no_rrd, spawn,
              view, view_port, no_browser, no_raster, force, progress, as_json):
    """Image SPECIMEN by sub-sampling on the simulated stage: plan, scan, reconstruct, compare.

    Several files: one run folder per file in --out DIR and one summary table (DIR/summary.csv,
    DIR/summary.md). Every file is read and checked before the first run; a bad one stops the
    batch with a line naming it (exit 2). A run that fails later is a row marked failed and the
    command exits 1 after the others.
    """
    settings = dict(pattern=pattern, fraction=fraction, controller=controller, recon=recon, line_rate_Hz=line_rate,
                    frame_time_s=frame_time, seed=seed, shape=grid, levelling=levelling,
                    equal_time_raster=False if no_raster else None, path_reference=path_reference,
                    path_offsets=True if path_offsets else None, path_drift=False if no_path_drift else None,
                    uncertainty=True if uncertainty else None, instrument=instrument,
                    mpc=mpc_config(tuning, horizon, weighting, gamma, j_max),
                    adaptive=adaptive_config(first_round, round_size, no_pipeline), feed=feed_config(preview, lead))
    if len(specimens) > 1:
        for flag, on in (("--rrd", rrd_path is not None), ("--spawn", spawn), ("--view", view),
                         ("--view-port", view_port is not None)):
            if on:
                raise InputError(f"{flag} applies to one file; {len(specimens)} files are given")
        _batch(specimens, out_dir, settings, config_file, size, z_range, channel, model_path, not no_rrd, force,
               progress and not as_json, as_json)
        return
    specimen = specimens[0]
    # a first run: the closed-loop kernels start compiling in a child before the job's imports
    # (function-level on purpose: the imaging imports cost about a second the child overlaps)
    from ..imaging.warmup import start_early_scan_warmup, stop_warmup

    early = start_early_scan_warmup()
    from ..imaging import image_file  # after the child started (above)

    try:
        run, written, out_dir = image_file(
            specimen, out_dir, size_m=size, z_range_m=z_range, channel=channel, model=load_stage(model_path),
            rrd=not no_rrd, rrd_path=rrd_path, force=force, spawn=spawn, progress=progress and not as_json, view=view,
            view_port=view_port, early_warmup=early, config_file=config_file, **settings)
    finally:
        stop_warmup(early)      # a run that failed early: the child's work is only a cache
    if as_json:
        print_json({**run.report, "out_dir": out_dir})
    else:
        _summary(specimen, run, written, out_dir)
    if view:
        serve(written["run.rrd"], view_port, no_browser, err=as_json)


def _batch(specimens, out_dir, settings, config_file, size, z_range, channel, model_path, rrd, force, progress,
           as_json):
    """Several files: check all, run each, print each run's summary and the table."""
    from ..imaging.batch import plan_batch, run_batch, summary_markdown  # as image_file: the early warm-up's order

    model = load_stage(model_path)
    cfg, items, out_dir = plan_batch(specimens, out_dir, size_m=size, z_range_m=z_range, channel=channel, model=model,
                                     rrd=rrd, force=force, **settings)
    if not as_json:
        click.echo(f"{len(items)} files checked; run folders in {out_dir}/")

    def done(item, run, written, err):
        if as_json:
            return
        if err is not None:
            click.echo(f"{item.path}: FAILED: {err}")
        else:
            _summary(item.path, run, written, item.run_dir)

    rows, files = run_batch(cfg, items, out_dir, model=model, rrd=rrd, force=force, progress=progress,
                            config_file=config_file, on_done=done)
    if as_json:
        print_json({"out_dir": out_dir, "rows": rows, "files": files})
    else:
        click.echo("")
        click.echo(summary_markdown(rows, out_dir), nl=False)
        for v in files.values():
            click.echo(f"  wrote {v}")
    failed = [r["file"] for r in rows if r["status"] != "ok"]
    if failed:
        click.echo(f"{len(failed)} of {len(rows)} files failed: {', '.join(failed)}", err=True)
        raise SystemExit(1)


def _summary(specimen, run, written, out_dir):
    r = run.report
    t = r["times_s"]
    rc = r["reconstruction"]
    stem = os.path.splitext(os.path.basename(specimen))[0] or "specimen"
    pth = r.get("path")
    what = (f"path {pth['length_m'] * 1e6:.0f} um at {pth['speed_m_per_s'] * 1e6:.3g} um/s" if pth
            else f"{r['sampling']['n_targets']} targets")
    click.echo(f"{stem}: {r['sampling']['pattern']} {r['sampling']['fraction']:.1%} of "
               f"{r['specimen']['shape'][0]}x{r['specimen']['shape'][1]} px over "
               f"{r['specimen']['size_m'][0] * 1e6:.3g} um, {what}")
    click.echo(f"  time {t['total']:.2f} s (" + ", ".join(f"{k} {t[k]:.2f}" for k in
                                                          ("move", "engage", "prescan", "scan", "tipup", "compute")
                                                          if k in t)
               + f"); full raster {r['raster_time_s']:.0f} s -> x{r['speed_up']:.1f}")
    ad = r.get("adaptive")
    if ad:
        click.echo(f"  {ad['n_rounds']} adaptive rounds ({' + '.join(map(str, ad['counts']))} μ-paths, "
                   f"{'pipelined' if ad['pipelined'] else 'not pipelined'}): computing {ad['compute_cpu_s']:.2f} s CPU, "
                   f"{ad['wait_s']:.2f} s charged as compute")
        if ad["n_unplaced"]:
            click.echo(f"  WARNING: {ad['n_unplaced']} of {ad['n_budget']} μ-paths found no free place (the fraction is "
                       f"near what μ-paths of this length can pack): a smaller --fraction")
    et = r["equal_time_raster"]
    ai = r.get("as_instrument")
    inst = (r.get("instrument") or {}).get("name", "")
    if ai:
        ref = ai["reference_raster"]
        click.echo(f"  as the instrument would score it ({inst}; against a simulated {ref['line_rate_Hz']:g} Hz "
                   f"reference raster, the authors' protocol):")
        a = ai["reconstruction"] or ai["equal_time_raster"]       # a raster run is scored as a raster
        click.echo(f"    {'reconstruction' if ai['reconstruction'] else 'image'} ({rc['method']}): "
                   f"PSNR {a['psnr_db']:.2f} dB, SSIM {a['ssim']:.3f}")
        if ai["reconstruction"] and ai["equal_time_raster"] and et:
            b = ai["equal_time_raster"]
            click.echo(f"    raster in the same time ({et['line_rate_Hz']:.2f} Hz): PSNR {b['psnr_db']:.2f} dB, "
                       f"SSIM {b['ssim']:.3f}")
            g = ai["gain_db"]
            click.echo(f"    -> sub-sampling gains {g:+.2f} dB over the raster of the same time" if g >= 0 else
                       f"    -> the raster of the same time wins, by {-g:.2f} dB: sub-sampling does not pay here")
        click.echo("  against the specimen itself (what no instrument can measure):")
    pre = "    " if ai else "  "
    click.echo(f"{pre}reconstruction ({rc['method']}): PSNR {rc['psnr_db']:.2f} dB, SSIM {rc['ssim']:.3f}")
    if et:
        click.echo(f"{pre}raster in the same time ({et['line_rate_Hz']:.2f} Hz): PSNR {et['psnr_db']:.2f} dB, "
                   f"SSIM {et['ssim']:.3f}")
        if rc.get("psnr_db") is not None and et["psnr_db"] > rc["psnr_db"] and et["ssim"] > rc["ssim"]:
            click.echo(f"{pre}-> the raster of the same time is better on both (PSNR {et['psnr_db'] - rc['psnr_db']:+.2f} "
                       f"dB, SSIM {et['ssim'] - rc['ssim']:+.3f}): sub-sampling does not pay on this specimen")
    un = r.get("uncertainty") or {}
    if un.get("available"):
        cal = un["calibration"]
        if un.get("sigma"):
            click.echo(f"  σ: {un['sigma']}")
        click.echo(f"  uncertainty ({un['method']}): mean σ {un['mean_std_m'] * 1e9:.3g} nm; {cal['within_1sigma']:.3f} / "
                   f"{cal['within_2sigma']:.3f} of the true errors at unsampled pixels within ±1σ / ±2σ (target "
                   f"{cal['target_1sigma'][0]:.2f}-{cal['target_1sigma'][1]:.2f} / {cal['target_2sigma'][0]:.2f}-"
                   f"{cal['target_2sigma'][1]:.2f})")
    tr = r.get("tracking") or {}
    if pth and tr.get("rms_m") is not None:
        click.echo(f"  tracking error RMS {tr['rms_m'] * 1e9:.1f} nm, max {tr['max_m'] * 1e9:.1f} nm")
    if r["lost_targets"]:
        click.echo(f"  WARNING: {len(r['lost_targets'])} targets never settled and were not measured")
    click.echo(f"  wrote {out_dir}/ ({', '.join(sorted(k for k in written if '.' in k))})")
    if "viewer" in written:
        click.echo(f"  {written['viewer']}")
