"""``afmscan plan`` and ``afmscan scan``: a sub-sampling plan, and its simulated scan."""

from __future__ import annotations

import click

from ._app import main, print_json
from .options import (adaptive_config, adaptive_options, feed_config, feed_options, input_path, instrument_option,
                      json_option, length, load_stage, model_option, mpc_config, mpc_options, output_path, plan_options)
from .._shared.fileio import check_output
from ..io.read import read_specimen
from ..io.samples import write_samples_csv
from ..plan.planner import save_plan_csv
from ..sim.jobs import plan_job, scan_job


@main.command("plan")
@plan_options
@adaptive_options
@mpc_options
@model_option
@instrument_option
@click.option("--save", type=output_path(dir_okay=False), default=None, help="Write the ordered targets as CSV.")
@click.option("--force", is_flag=True, help="Overwrite --save if it exists.")
@json_option
def plan_cmd(shape, size, pattern, fraction, mupath_length, ordering, line_rate, seed, first_round, round_size,
             no_pipeline, tuning, horizon, weighting, gamma, j_max, model_path, instrument, save, force, as_json):
    """Plan a sub-sampled scan: targets, visit order, travel and predicted time per state."""
    if save:
        check_output(save, overwrite=force, name="--save")
    plan, out = plan_job(load_stage(model_path), shape, size, pattern, fraction, mupath_length, ordering,
                         line_rate, seed, mpc_config(tuning, horizon, weighting, gamma, j_max),
                         adaptive=adaptive_config(first_round, round_size, no_pipeline), instrument=instrument)
    if save:
        save_plan_csv(plan, save, force)
        out["saved_to"] = save
    if as_json:
        print_json(out)
        return
    if out.get("kind") == "continuous path":
        prm = ", ".join(f"{k} {v:.4g}" for k, v in out["parameters"].items())
        click.echo(f"{pattern} path on {plan.shape[0]}x{plan.shape[1]} px over {size * 1e6:g} um: fraction "
                   f"{out['fraction']:.4f}, length {out['length_m'] * 1e6:.1f} um at {out['speed_m_per_s'] * 1e6:.3g} "
                   f"um/s (peak {out['peak_speed_m_per_s'] * 1e6:.3g} um/s), {out['duration_s']:.2f} s; {prm}")
    else:
        click.echo(f"{pattern} plan on {plan.shape[0]}x{plan.shape[1]} px over {size * 1e6:g} um: {out['n_targets']} targets, "
                   f"fraction {out['fraction']:.4f}, travel {out['travel_m'] * 1e6:.1f} um ({out['ordering']})")
        click.echo("  travel by ordering: " + ", ".join(f"{k} {v * 1e6:.1f} um"
                                                       for k, v in out["travel_by_ordering_m"].items()))
        if "rounds" in out:
            rd = out["rounds"]
            click.echo(f"  rounds: {' + '.join(map(str, rd['counts']))} μ-paths; the first {rd['known_rounds']} "
                       f"are the a-priori plan, the later ones shown as chosen on a flat estimate (a scan chooses "
                       f"them from its data)")
    click.echo("  predicted: " + ", ".join(f"{k} {v:.2f} s" for k, v in out["times_s"].items())
               + f"; raster at {line_rate:g} Hz {out['raster_time_s']:.0f} s (x{out['speed_up']:.1f}); "
               f"instrument {out['instrument']['name']}")


@main.command("scan")
@click.option("--specimen", required=True, type=input_path(dir_okay=False),
              help="Height map (.npy metres, .png/.tif, .gwy, .gsf, .mi, .nid).")
@plan_options
@adaptive_options
@click.option("--z-range", default=None, callback=length, help="Height range of an 8/16-bit image (PNG/TIFF).")
@click.option("--controller", type=click.Choice(["mpc", "linear"]), default="mpc", show_default=True)
@mpc_options
@feed_options
@model_option
@instrument_option
@click.option("--samples", type=output_path(dir_okay=False), default=None,
              help="Write the measured samples (with actual positions) as CSV.")
@click.option("--force", is_flag=True, help="Overwrite --samples if it exists.")
@click.option("--progress/--no-progress", default=True, show_default=True, help="Progress bar on stderr.")
@json_option
def scan_cmd(specimen, shape, size, pattern, fraction, mupath_length, ordering, line_rate, seed, first_round,
             round_size, no_pipeline, z_range, controller, tuning, horizon, weighting, gamma, j_max, preview, lead,
             model_path, instrument, samples, force, progress, as_json):
    """Simulate the sub-sampled scan of a specimen on the closed-loop stage."""
    adaptive = adaptive_config(first_round, round_size, no_pipeline)
    if samples:
        check_output(samples, overwrite=force, name="--samples")
    config = mpc_config(tuning, horizon, weighting, gamma, j_max)
    spec = read_specimen(specimen, size_m=size, z_range_m=z_range)
    plan, res, out = scan_job(load_stage(model_path), spec, shape, pattern, fraction, mupath_length, ordering,
                              line_rate, seed, controller, config, progress=progress and not as_json,
                              adaptive=adaptive, feed=feed_config(preview, lead), instrument=instrument)
    out["specimen"] = specimen
    if samples:
        write_samples_csv(samples, res.samples, force)
        out["samples_csv"] = samples
    if as_json:
        print_json(out)
        return
    t = res.times_s
    what = "a continuous" if getattr(plan, "continuous", False) else f"{plan.n_targets}"
    click.echo(f"scanned {what} {pattern} {'path' if what.startswith('a ') else 'targets'} "
               f"({out['fraction']:.1%} of {plan.shape[0]}x{plan.shape[1]} px) "
               f"in {t['total']:.2f} s simulated ({out['wall_time_s']:.1f} s wall) on {out['instrument']['name']}")
    click.echo("  " + ", ".join(f"{k} {t[k]:.2f} s ({out['time_shares'][k]:.0%})" for k in out["time_shares"]))
    click.echo(f"  raster at {line_rate:g} Hz: {out['raster_time_s']:.0f} s -> speed-up x{out['speed_up']:.1f}; "
               f"lost targets: {len(res.lost_targets)}")
    if "rounds" in out:
        ad = res.stats["adaptive"]
        click.echo(f"  {ad['n_rounds']} rounds ({' + '.join(map(str, ad['counts']))} μ-paths, "
                   f"{'pipelined' if ad['pipelined'] else 'not pipelined'}): computing {ad['compute_cpu_s']:.2f} s CPU, "
                   f"{ad['wait_s']:.2f} s charged")
