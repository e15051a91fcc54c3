"""``afmscan compare``: which pattern, fraction and speed to use, across every pattern."""

from __future__ import annotations

import click

from ._app import main, print_json
from ..io.level import LEVELLING
from .options import (adaptive_config, adaptive_options, config_option, feed_config, feed_options, input_path, instrument_option,
                      length, load_stage, model_option, mpc_config, mpc_options, number_list, output_path, shape)
from .. import units
from .._shared.sweeps import SweepRunner
from ..imaging.compare import compare_patterns
from ..imaging.compare_outputs import check_compare_outputs, compare_markdown, write_compare_outputs
from ..imaging.job import config_file_record
from ..io.read import read_specimen


@main.command("compare", short_help="Every pattern x fraction x speed on one specimen: quality against time.")
@click.argument("specimen", type=input_path(dir_okay=False))
@config_option
@click.option("--patterns", default=None,
              help="Comma-separated patterns (default: all 12: random, mupath, lines, raster, adaptive, spiral, "
                   "square-spiral, lissajous, rosette, cycloid, zigzag, rotated-lines).")
@click.option("--fractions", default=None, help="Comma-separated fractions of the grid's pixels (default 0.1,0.2).")
@adaptive_options
@click.option("--line-rates", default=None, help="Comma-separated line rates that set the tip speed (default 1Hz).")
@click.option("--shape", "grid", default=None, callback=shape,
              help="Grid of the comparison (default: the file's, shrunk to 256 px on its long side).")
@click.option("--size", default=None, callback=length,
              help="Image width where the file has no physical size (PNG/TIFF/NPY; default 5um).")
@click.option("--z-range", default=None, callback=length, help="Height range of an 8/16-bit PNG/TIFF (default 100nm).")
@click.option("--controller", type=click.Choice(["mpc", "linear"]), default=None, help="Stage controller (default mpc).")
@mpc_options
@feed_options
@click.option("--recon", default=None, help="Reconstruction method (default auto).")
@click.option("--level", "levelling", type=click.Choice(list(LEVELLING)), default=None,
              help="Levelling before the scans (default plane).")
@click.option("--seed", type=click.IntRange(min=0), default=None, help="Random seed (default 0).")
@model_option
@instrument_option
@click.option("--out", "out_dir", default=None, type=output_path(file_okay=False),
              help="Output folder: compare.csv, .json, .md, compare.png, examples.png (default "
                   "afmscan-out/<specimen name>-compare/).")
@click.option("--scheduler", default=None,
              help="dask scheduler address; 'synchronous' runs in-process. Default: a local cluster.")
@click.option("--workers", type=int, default=None,
              help="Workers of the local cluster (default 2; at most the usable cores and the memory budget).")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False), default=None,
              help="Result cache directory (default ~/.cache/afmscan).")
@click.option("--no-cache", is_flag=True, help="Recompute every case (results are still cached).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--force", is_flag=True, help="Replace an existing output folder.")
@click.option("--json", "as_json", is_flag=True, help="Print the table as JSON.")
def compare_cmd(specimen, config_file, patterns, fractions, first_round, round_size, no_pipeline, line_rates, grid, size, z_range,
                controller, tuning, horizon, weighting, gamma, j_max, preview, lead, recon, levelling, seed, model_path,
                instrument, out_dir, scheduler, workers, cache_dir, no_cache, quiet, force, as_json):
    """Plan, scan on the stage and reconstruct SPECIMEN with every pattern x fraction x line rate;
    tabulate quality against time beside the raster that takes the same time."""

    pats = number_list(patterns, str, "--patterns")
    frs = number_list(fractions, float, "--fractions")
    lrs = number_list(line_rates, units.parse_frequency, "--line-rates")
    adaptive = adaptive_config(first_round, round_size, no_pipeline)
    mpc = mpc_config(tuning, horizon, weighting, gamma, j_max)
    out_dir = check_compare_outputs(out_dir, force, specimen)
    spec = read_specimen(specimen, size_m=size, z_range_m=z_range)
    runner = SweepRunner(cache_dir, scheduler, n_workers=workers, progress=not (quiet or as_json),
                         use_cache=not no_cache)
    res = compare_patterns(spec, pats, frs, lrs, grid, controller, recon, seed, load_stage(model_path),
                           mpc=mpc, levelling=levelling, runner=runner, progress=not (quiet or as_json),
                           adaptive=adaptive, feed=feed_config(preview, lead), instrument=instrument)
    if config_file is not None:
        res.summary["config_file"] = config_file_record(config_file)[0]
    files = write_compare_outputs(res, out_dir, force, config_file=config_file)
    if as_json:
        print_json({"specimen": res.specimen, "rows": res.rows, "summary": res.summary, "files": files})
        return

    click.echo(compare_markdown(res), nl=False)
    for v in files.values():
        click.echo(f"  wrote {v}")
