"""``afmscan bench ...``: benchmarks that print figures, with ratios against peers run in the same process."""

from __future__ import annotations

import os

import click

from ._app import bench, print_json
from .options import (frequency, input_path, instrument_option, json_option, length, load_stage, model_option,
                      mpc_config, mpc_options, number_list, output_path, protect_inputs)
from .._shared.errors import InputError
from .._shared.fileio import check_output
from .._shared.sweeps import SweepRunner
from .._shared.validate import check_int
from ..bench.adaptive_bench import bench_adaptive, format_markdown, write_adaptive_outputs
from ..bench.control_bench import bench_control
from ..bench.export_bench import bench_export
from ..bench.fuzz import READERS
from ..bench.fuzz_bench import bench_fuzz
from ..bench.holdout_bench import DEFAULT_METHODS, holdout_check, VOLTS_TO_M
from ..bench.image_bench import bench_image, PHASES
from ..bench.offsets_bench import format_offsets_table, run_offsets_bench
from ..bench import phase_bench
from ..bench.phase_transition import check_config, PhaseConfig
from ..bench.recon_bench import (default_image_paths, discover_images, format_summary, result_to_json,
                                 run_recon_bench, write_outputs)
from ..bench.scan_bench import bench_scan
from ..control import design_controller
from ..imaging.twin_bench import bench_twin
from ..plan.adaptive import adaptive_config
from ..recon.api import get_method
from ..recon.path_offsets import N_OUTER
from ..sim.instrument import load_instrument
from ..studies.faults import fault_study
from .._shared.validate import check_choice


@bench.command("control")
@model_option
@mpc_options
@click.option("--blocks", type=int, default=100, show_default=True,
              help="Timed closed-loop blocks of --block samples.")
@click.option("--block", type=int, default=1000, show_default=True)
@click.option("--cvxpy-qps", type=int, default=200, show_default=True, help="QPs solved by CVXPY.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@json_option
def bench_control_cmd(model_path, tuning, horizon, weighting, gamma, j_max, blocks, block, cvxpy_qps, seed, as_json):
    """Closed-loop sample cost; FGM accuracy and speed against DAQP (and OSQP, CVXPY) on the same QPs."""
    if blocks < 1 or block < 1 or cvxpy_qps < 1:
        raise InputError("--blocks, --block and --cvxpy-qps must be positive")
    model = load_stage(model_path)
    r = bench_control(model, mpc_config(tuning, horizon, weighting, gamma, j_max), seed=seed, block=block,
                      n_blocks=blocks, n_cvxpy=cvxpy_qps,
                      progress=lambda msg: click.echo(f"bench control: {msg}", err=True))
    if as_json:
        print_json(r)
        return
    c, cl = r["config"], r["closed_loop"]
    click.echo(f"tuning: N = {c['horizon']}, {c['weighting']}, R = {c['gamma']:g} I, J = {c['J_max']}; "
               f"kappa(H) {r['kappa']:.1f}")
    click.echo(f"closed-loop sample (two axes, estimator, truth plant, FGM): median {cl['mpc']['median_us']:.3f} us "
               f"(p10 {cl['mpc']['p10_us']:.3f}, p99 {cl['mpc']['p99_us']:.3f}; {cl['real_time_factor']:.0f}x real "
               f"time); linear law {cl['linear']['median_us']:.3f} us")

    def f3(d):
        return "-" if d is None else f"{d['p50']:.2e} / {d['p99']:.2e} / {d['max']:.2e}"

    for name, s in r["qp_sets"].items():
        a = s["accuracy"]
        click.echo(f"{name}: {s['n_qp']} QPs of {s['qp_size']} variables, {s['n_active']} with an active bound")
        click.echo(f"  FGM vs DAQP, p50 / p99 / max: error {f3(a['error'])}, cost gap {f3(a['cost_gap'])}")
        if s["n_active"]:
            click.echo(f"  on the active QPs: error {f3(a['error_active'])}")
        d = s["daqp"]
        note = "" if s["accuracy_targets_met"] else " (NOT at the accuracy targets: no speed claim)"
        click.echo(f"  per QP: FGM {s['fgm_us']:.3f} us; DAQP per call from Python {d['python_call_us']:.2f} us "
                   f"({s['daqp_python_over_fgm']:.1f}x the FGM){note}")
        click.echo(f"    DAQP's own timer: factor H + solve {d['mimo_setup_solve_us']:.2f} us MIMO, "
                   f"{d['axes_setup_solve_us']:.2f} us as two axis QPs ({s['daqp_setup_solve_over_fgm']:.1f}x the FGM); "
                   f"solve only (H factored once) {d['mimo_solve_us']:.3f} / {d['axes_solve_us']:.3f} us "
                   f"({s['daqp_solve_over_fgm']:.2f}x); DAQP iterations median {d['iterations_median']:.0f}, "
                   f"max {d['iterations_max']}")
    o = r["other_solvers_random_steps"]
    click.echo(f"random steps, other solvers: OSQP {o['osqp_us']:.1f} us (max error {o['osqp_max_error']:.1e}), "
               f"CVXPY {o['cvxpy_us']:.0f} us (max error {o['cvxpy_max_error']:.1e})")
    for k, v in r["targets"].items():
        click.echo(f"  target {k}: {'PASS' if v else 'MISS'}")


@bench.command("scan")
@model_option
@mpc_options
@click.option("--pattern", type=click.Choice(["random", "mupath", "lines"]), default="mupath", show_default=True)
@click.option("--fraction", type=float, default=0.1, show_default=True)
@click.option("--line-rate", default="1Hz", callback=frequency, show_default=True)
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@instrument_option
@json_option
def bench_scan_cmd(model_path, tuning, horizon, weighting, gamma, j_max, pattern, fraction, line_rate, seed, instrument,
                   as_json):
    """The hardware μ-path case (512 px, 5 um, 10 %, 1 Hz): breakdown, speed-up, wall time."""
    r = bench_scan(load_stage(model_path), fraction=fraction, line_rate_Hz=line_rate, seed=seed, pattern=pattern,
                   config=mpc_config(tuning, horizon, weighting, gamma, j_max), instrument=instrument)
    if as_json:
        print_json(r)
        return
    t = r["times_s"]
    click.echo(f"{r['case']}, instrument {r['instrument']}: {r['n_targets']} targets, ordering {r['ordering']}, travel {r['travel_m'] * 1e6:.0f} um")
    click.echo("  " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))
    click.echo(f"  raster {r['raster_time_s']:.0f} s -> x{r['speed_up']:.1f}; the instrument: {r['hardware_total_s']:.0f} s "
               f"vs {r['hardware_raster_s']:.0f} s (simulated/instrument = {r['vs_hardware']:.2f})")
    click.echo(f"  wall time: plan {r['plan_wall_s']:.1f} s, simulation {r['simulation_wall_s']:.1f} s")
    for k, v in r["targets"].items():
        click.echo(f"  target {k}: {'PASS' if v else 'MISS'}")


@bench.command("recon")
@click.option("--images", multiple=True,
              help="Height maps: directories or files (.npy metres, .gwy, .gsf, .png, .tif, .mi, .nid; "
                   "repeat or comma-separate); default ../shared/data/afm, else samples/.")
@click.option("--fractions", default="0.1,0.15,0.2,0.3", show_default=True)
@click.option("--patterns", default="random,mupath", show_default=True)
@click.option("--methods", default=None, help="Comma-separated methods (default: all).")
@click.option("--sizes", default="256,512", show_default=True,
              help="Image sizes N: native size, or 2x bicubic upsampling of N/2 maps.")
@click.option("--mupath-px", type=int, default=None,
              help="μ-path length in pixels (default round(51 N / 512): 500 nm at 512 px over 5 um).")
@click.option("--out", "out_dir", default="afmscan-out/bench-recon", show_default=True,
              type=output_path(file_okay=False), help="Directory for the CSV, JSON, Markdown and figures.")
@click.option("--scheduler", default=None,
              help="dask scheduler ADDRESS, or 'synchronous' to run in this process "
                   "(default: a local cluster of --workers processes, 1 thread each).")
@click.option("--workers", type=int, default=None,
              help="Workers of the local cluster (default 2; at most the usable cores and the memory budget).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--force", is_flag=True, help="Overwrite existing result files in --out.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary and rows as JSON.")
def bench_recon_cmd(images, fractions, patterns, methods, sizes, mupath_px, out_dir, scheduler, workers,
                    seed, force, as_json):
    """Reconstruction quality and time: CS methods against biharmonic and linear baselines."""
    paths = protect_inputs([p for spec in images for p in number_list(spec, str, "--images")]) if images \
        else default_image_paths()
    if not paths:
        raise InputError("no images found (../shared/data/afm, samples/): pass --images DIR or FILES")
    files = discover_images(paths)
    if mupath_px is not None and mupath_px < 1:
        raise InputError(f"--mupath-px must be >= 1, got {mupath_px}")
    check_output(out_dir, overwrite=force, kind="folder", name="--out", parents=True)
    step = {"next": 0}

    def progress(done, total):
        if done >= step["next"] or done == total:
            click.echo(f"bench recon: {done}/{total} cases", err=True)
            step["next"] = done + max(1, total // 10)

    result = run_recon_bench(
        files, fractions=number_list(fractions, float, "--fractions"),
        patterns=number_list(patterns, str, "--patterns"),
        methods=number_list(methods, str, "--methods"),
        sizes=number_list(sizes, int, "--sizes"), mupath_px=mupath_px, seed=seed, scheduler=scheduler,
        workers=workers, progress=progress)
    written = write_outputs(result, out_dir, overwrite=force)
    if as_json:
        print_json({**result_to_json(result), "written": [str(p) for p in written]})
        return
    click.echo(format_summary(result))
    click.echo(f"wrote {', '.join(str(p) for p in written)}")


@bench.command("faults")
@model_option
@mpc_options
@click.option("--no-margins", is_flag=True, help="Skip the mismatch-margin search.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@json_option
def bench_faults_cmd(model_path, tuning, horizon, weighting, gamma, j_max, no_margins, seed, as_json):
    """Faults in the simulated hardware, and the model mismatch the MPC tolerates."""
    ctrl = design_controller(load_stage(model_path), mpc_config(tuning, horizon, weighting, gamma, j_max))
    r = fault_study(ctrl, seed=seed, margins=not no_margins)
    weighting = ctrl.config.weighting
    r["weighting"], r["gamma"], r["horizon"], r["J_max"] = weighting, ctrl.config.gamma, ctrl.config.horizon, \
        ctrl.config.J_max
    if as_json:
        print_json(r)
        return
    ms = lambda t: "never" if t is None else f"{t * 1e3:.2f}"  # noqa: E731
    click.echo(f"{weighting} weighting, N = {ctrl.config.horizon}, R = {ctrl.config.gamma:g} I, J = {ctrl.config.J_max}; "
               f"5 um step, then a 64 px μ-path scan")
    click.echo(f"{'case':32s} {'settle 20 nm x / y [ms]':24s} {'stable':7s} {'scan [s]':9s} lost")
    for name, c in r["cases"].items():
        t = c["step_settle_time_abs_s"]
        click.echo(f"{name:32s} {ms(t['x']) + ' / ' + ms(t['y']):24s} {str(c['step_stable']):7s} "
                   f"{c['scan_total_s']:<9.2f} {len(c['scan_lost_targets'])}")
    if r["margins"]:
        mg = r["margins"]
        click.echo(f"tolerated: gain {mg['gain_error']['down']:+.0%} .. {mg['gain_error']['up']:+.0%}, "
                   f"resonances {mg['resonance_shift']['down']:+.0%} .. {mg['resonance_shift']['up']:+.0%}, "
                   f"extra delay up to {mg['extra_delay_samples']} samples")


@bench.command("export")
@model_option
@mpc_options
@click.option("--rounds", type=int, default=5, show_default=True, help="Repeated measurements (medians).")
@click.option("--repeat", type=int, default=40, show_default=True, help="Passes over the logged samples per timing.")
@json_option
def bench_export_cmd(model_path, tuning, horizon, weighting, gamma, j_max, rounds, repeat, as_json):
    """The exported C controller (float, Q3.28) against afmscan's numba kernels: errors and time per call."""
    check_int(rounds, "--rounds", minimum=1, maximum=100)
    check_int(repeat, "--repeat", minimum=1, maximum=10_000)
    ctrl = design_controller(load_stage(model_path), mpc_config(tuning, horizon, weighting, gamma, j_max))
    r = bench_export(ctrl, rounds, repeat, progress=lambda msg: click.echo(f"bench export: {msg}", err=True))
    if as_json:
        print_json(r)
        return
    ops = r["operations"]
    click.echo(f"multiply-adds per sample: {ops['total']} (estimator {ops['estimator']}, error state "
               f"{ops['error_state']}, FGM {ops['fgm']} at J = {ops['J_max']}; the dense MIMO FGM would need "
               f"{ops['fgm_dense_mimo']})")
    for key in ("float", "Q3.28"):
        c, t = r[key]["checks"], r[key]["timing_median"]
        click.echo(f"{key}: " + ", ".join(f"{k} {v:.3g}" for k, v in c.items()
                                          if isinstance(v, (int, float)) and ("error" in k or "mismatch" in k)))
        click.echo(f"  C FGM {t['c_fgm_us']:.2f} us vs numba {t['numba_fgm_batch_us']:.2f} us "
                   f"(x{t['fgm_ratio_c_over_numba']:.2f}); C step {t['c_step_us']:.2f} us vs numba closed-loop "
                   f"sample {t['numba_closed_loop_sample_us']:.2f} us (x{t['step_ratio_c_over_numba_loop']:.2f}); "
                   f"-O3 -march=native: FGM {r[key]['native_us']['fgm']:.2f} us, step {r[key]['native_us']['step']:.2f} us")
        ins = r[key].get("instructions_per_call_O2")
        if ins:
            click.echo(f"  instructions per call (-O2, callgrind): FGM {ins['fgm']:.0f}, step {ins['step']:.0f}")


@bench.command("image")
@click.argument("specimen", required=False, type=input_path(dir_okay=False))
@click.option("--runs", type=int, default=3, show_default=True, help="Warm runs after the first (medians).")
@click.option("--recon", default=None, help="Reconstruction method passed to afmscan image (default: the library's).")
@instrument_option
@json_option
def bench_image_cmd(specimen, runs, recon, instrument, as_json):
    """Where afmscan image's time goes: phase table of a first run (empty caches) and warm runs."""
    check_int(runs, "--runs", minimum=1, maximum=20)
    extra = (["--recon", recon] if recon else []) + ["--instrument", instrument.path or instrument.name]
    r = bench_image(specimen, runs, extra,
                    progress=lambda msg: click.echo(f"bench image: {msg}", err=True))
    if as_json:
        print_json(r)
        return
    click.echo(f"afmscan image {r['specimen']} --instrument {instrument.name} ({r['reconstruction']['method']}, PSNR "
               f"{r['reconstruction']['psnr_db']:.2f} dB); simulated scan {r['simulated_s']:.1f} s")
    click.echo(f"{'phase':18s} {'first run [s]':>14s} {'warm [s]':>10s}")
    for k in PHASES:
        label = k + "*" if k in ("raster", "reference_raster") else k
        click.echo(f"{label:18s} {r['first'][k]:14.2f} {r['warm'][k]:10.2f}")
    click.echo("* in threads beside the reconstruction (the equal-time raster, the reference raster); raster_wait is "
               "what the first adds")
    click.echo(f"warm run {r['speed_vs_scan']:.1f}x faster than the scan it simulates; "
               f"afmscan --help {r['help_s']:.3f} s")
    for k, v in r["targets"].items():
        click.echo(f"  target {k}: {'PASS' if v else 'MISS'}")


@bench.command("adaptive")
@click.option("--images", multiple=True,
              help="Height maps: directories or files (repeat or comma-separate); default ../shared/data/afm.")
@click.option("--maps", default=None, help="Only these map names (comma-separated, e.g. grid,PTO).")
@click.option("--size", "size_px", type=int, default=512, show_default=True,
              help="Grid N: native N, or 2x bicubic upsampling of N/2 maps.")
@click.option("--field", "field_m", default="5um", callback=length, show_default=True,
              help="Physical width of every field.")
@click.option("--fractions", default="0.05,0.1,0.15", show_default=True)
@click.option("--first-round", type=float, default=None, help="Share of the budget in the first round (default 0.4).")
@click.option("--round-size", type=float, default=None, help="Share of the budget per later round (default 0.15).")
@click.option("--rule", default=None,
              help="Selection rule once data exist: std_slope (GMRF std x slope) or erd (slope x distance^2); "
                   "default the library's.")
@click.option("--ablation", is_flag=True, help="Also at 10 %: spread-out only (no data used) and not pipelined.")
@click.option("--figure-map", default="SBS-PMMA", show_default=True, help="Map of the figure of the rounds.")
@click.option("--figure-dpi", type=click.FloatRange(min=30, max=300), default=110, show_default=True,
              help="Resolution of rounds.png.")
@click.option("--figure-colours", type=click.IntRange(min=42, max=256), default=None,
              help="Quantise rounds.png to this many colours (a smaller file, e.g. for docs/).")
@click.option("--out", "out_dir", default="afmscan-out/bench-adaptive", show_default=True,
              type=output_path(file_okay=False), help="Folder for results.json, results.md, rounds.png.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--force", is_flag=True, help="Replace an existing --out folder.")
@json_option
def bench_adaptive_cmd(images, maps, size_px, field_m, fractions, first_round, round_size, rule, ablation, figure_map,
                       figure_dpi, figure_colours, out_dir, seed, force, as_json):
    """Adaptive μ-paths against the fixed μ-path plan on the real maps: PSNR, SSIM, time, matching fraction."""
    paths = protect_inputs([p for spec in images for p in number_list(spec, str, "--images")]) if images \
        else default_image_paths()
    if not paths:
        raise InputError("no images found (../shared/data/afm, samples/): pass --images DIR or FILES")
    check_output(os.path.abspath(out_dir), overwrite=force, kind="folder", name="--out", parents=True)
    result = bench_adaptive(discover_images(paths), size=size_px, size_m=field_m,
                            fractions=number_list(fractions, float, "--fractions"), seed=seed,
                            config=adaptive_config(first_round, round_size, rule=rule), ablation=ablation,
                            figure_map=figure_map, maps=number_list(maps, str, "--maps"),
                            progress=lambda msg: click.echo(f"bench adaptive: {msg}", err=True))
    written = write_adaptive_outputs(result, out_dir, force, figure_dpi, figure_colours)
    if as_json:
        print_json({k: v for k, v in result.items() if k != "figure"} | {"written": written})
        return
    click.echo(format_markdown(result), nl=False)
    click.echo(f"wrote {', '.join(written.values())}")


@bench.command("fuzz")
@click.option("--per-reader", type=click.IntRange(min=1, max=10_000_000), default=20_000, show_default=True,
              help="Mutated files read per reader.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--reader", "readers", multiple=True, help="Only this reader (repeatable): png, tif, npy, gwy, gsf, "
              "mi_ascii, mi_binary, nid, npz.")
@json_option
def bench_fuzz_cmd(per_reader, seed, readers, as_json):
    """Seeded mutated files of every format through its reader: each must read or be refused (exit 2)."""
    for r in readers:
        check_choice("--reader", r, READERS)
    r = bench_fuzz(per_reader, seed, readers or None,
                   progress=None if as_json else (lambda msg: click.echo(f"bench fuzz: {msg}", err=True)))
    if as_json:
        print_json(r)
        return
    click.echo(f"{'reader':<10} {'files':>7} {'read':>7} {'refused':>7} {'internal':>8} {'warning':>7} {'slow':>5} "
               f"{'seconds':>8}")
    for x in r["readers"]:
        click.echo(f"{x['reader']:<10} {x['files']:>7} {x['ok']:>7} {x['user_error']:>7} {x['internal_error']:>8} "
                   f"{x['warning']:>7} {x['slow']:>5} {x['seconds']:>8.1f}")
        for f in x["failures"][:5]:
            click.echo(f"  #{f['index']} {f['outcome']}: {f['error']} ({f['mutation'][:80]})")
    click.echo(f"total {r['seconds']:.0f} s: {r['internal_errors']} internal errors, {r['warnings']} warnings, "
               f"{r['slow']} slow reads")


@bench.command("twin")
@click.option("--data", "data_path", type=input_path(dir_okay=False), default=None,
              help="The published runs (default: shared/data/instrument/npxy100a_cs20ng_2019.json beside the "
                   "project).")
@click.option("--instrument", default=None, metavar="NAME|FILE.toml",
              help="Instrument profile (default npxy100a-2019).")
@click.option("--seeds", default="0,1,2", show_default=True, help="Seeds, comma separated.")
@click.option("--recon", default="bp", show_default=True, help="Reconstruction (the authors': bp).")
@click.option("--cases", default=None, help="Only these cases (rr, cs10@1Hz, raster@15Hz, ...).")
@json_option
def bench_twin_cmd(data_path, instrument, seeds, recon, cases, as_json):
    """The simulated instrument against the seed authors' published runs (issue 26's validation)."""
    get_method(recon)
    inst = load_instrument(instrument)
    seed_list = number_list(seeds, int, "--seeds")
    r = bench_twin(data_path, inst, seed_list, recon, cases=number_list(cases, str, "--cases"),
                   progress=lambda msg: click.echo(f"bench twin: {msg}", err=True))
    if as_json:
        print_json(r)
        return
    click.echo(f"bench twin: {r['instrument']} against the 2019-04-26 runs (calibration set), recon {r['recon']}, "
               f"seeds {','.join(map(str, r['seeds']))}; simulated mean +- sd")
    click.echo(f"{'case':14s} {'published PSNR/SSIM':>20s} {'simulated PSNR':>16s} {'SSIM':>13s}  verdict")
    for row in r["rows"]:
        ref, sim, ok = row["reference"], row["simulated"], row["pass"]
        verdict = " ".join(f"{k} {'PASS' if v else 'MISS'}" for k, v in ok.items())
        click.echo(f"{row['case']:14s} {ref['psnr_db']:10.2f} / {ref['ssim']:.2f} "
                   f"{sim['psnr_db']['mean']:9.2f} +- {sim['psnr_db']['sd']:.2f} {sim['ssim']['mean']:6.3f} +- "
                   f"{sim['ssim']['sd']:.3f}  {verdict}")
        if "times_s" in row:
            t = row["times_s"]
            click.echo("    times [s] " + ", ".join(f"{k} {t['reference'][k]:.2f}/{t['simulated'][k]['mean']:.2f}"
                                               for k in ("move", "engage", "prescan", "scan", "tipup", "total")))
        if "gain_db" in row:
            g = row["gain_db"]
            click.echo(f"    gain over the raster of the same time: published {g['reference']:+.2f} dB, simulated "
                       f"{g['simulated']['mean']:+.2f} +- {g['simulated']['sd']:.2f} dB")
    click.echo(f"{r['n_pass']} PASS, {r['n_miss']} MISS")


def _range_pair(text, name):
    vals = number_list(text, float, name)
    if len(vals) != 2:
        raise InputError(f"{name} must be LOW,HIGH (two numbers), got {text!r}")
    return tuple(vals)


@bench.command("phase")
@click.option("--size", "n_side", type=int, default=32, show_default=True, help="Images are SIZE x SIZE pixels.")
@click.option("--deltas", default="0.05,0.95", show_default=True, help="LOW,HIGH of delta = m/n (pattern fraction).")
@click.option("--delta-steps", type=int, default=20, show_default=True, help="Grid points in delta.")
@click.option("--rhos", default="0.02,0.97", show_default=True, help="LOW,HIGH of rho = k/m.")
@click.option("--rho-steps", type=int, default=20, show_default=True, help="Grid points in rho.")
@click.option("--trials", type=int, default=10, show_default=True, help="Trials per cell.")
@click.option("--patterns", default="random,mupath,lines,spiral", show_default=True,
              help="Sampling patterns (afmscan.plan; not raster or adaptive), comma-separated.")
@click.option("--methods", default="bp,wbp,bp-tv,tv", show_default=True,
              help="Reconstruction methods (afmscan.recon), comma-separated.")
@click.option("--family", type=click.Choice(["auto", "dct", "pwc"]), default="auto", show_default=True,
              help="Synthetic images: auto = DCT-sparse for bp/wbp and the baselines, piecewise constant for TV.")
@click.option("--iterations", type=int, default=1000, show_default=True, help="Iterations of every solver.")
@click.option("--mupath-px", type=int, default=3, show_default=True, help="μ-path length in pixels.")
@click.option("--images", multiple=True,
              help="Real height maps placed on the axes: directories or files (repeat or comma-separate); "
                   "default ../shared/data/afm (and braker/), else samples/.")
@click.option("--no-maps", is_flag=True, help="Leave the real maps out.")
@click.option("--psnr", "psnr_db", type=float, default=30.0, show_default=True,
              help="PSNR [dB] the maps' best k-term DCT approximation must reach.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--out", "out_dir", default="afmscan-out/bench-phase", show_default=True,
              type=output_path(file_okay=False),
              help="Folder for phase.json, phase.png, phase-probability.png, phase-maps.png.")
@click.option("--dpi", type=click.FloatRange(min=30, max=300), default=120, show_default=True)
@click.option("--scheduler", default=None,
              help="dask scheduler address; 'synchronous' runs in-process. Default: a local cluster.")
@click.option("--workers", type=int, default=None,
              help="Workers of the local cluster (default 2; at most the usable cores and the memory budget).")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False), default=None,
              help="Result cache directory (default ~/.cache/afmscan); a stopped run resumes from it.")
@click.option("--no-cache", is_flag=True, help="Recompute every column (results are still cached).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--force", is_flag=True, help="Replace an existing --out folder.")
@json_option
def bench_phase_cmd(n_side, deltas, delta_steps, rhos, rho_steps, trials, patterns, methods, family, iterations,
                    mupath_px, images, no_maps, psnr_db, seed, out_dir, dpi, scheduler, workers, cache_dir, no_cache,
                    quiet, force, as_json):
    """Phase-transition maps: recovery probability over delta = m/n and rho = k/m per pattern and method,
    the fitted 50 % curves beside the Donoho-Tanner curve, and where the real maps sit."""
    cfg = check_config(PhaseConfig(
        n_side=n_side, delta_range=_range_pair(deltas, "--deltas"), n_delta=delta_steps,
        rho_range=_range_pair(rhos, "--rhos"), n_rho=rho_steps, trials=trials,
        patterns=tuple(number_list(patterns, str, "--patterns") or ()),
        methods=tuple(number_list(methods, str, "--methods") or ()), family=family, iterations=iterations,
        mupath_px=mupath_px, seed=seed))
    if no_maps:
        files = []
    else:
        paths = protect_inputs([p for spec in images for p in number_list(spec, str, "--images")]) if images \
            else default_image_paths()
        if images and not paths:
            raise InputError("--images: no files given")
        files = discover_images(paths) if paths else []
    check_output(os.path.abspath(out_dir), overwrite=force, kind="folder", name="--out", parents=True)
    runner = SweepRunner(cache_dir, scheduler, n_workers=workers, progress=not (quiet or as_json),
                         use_cache=not no_cache)
    result = phase_bench.bench_phase(cfg, runner, files, psnr_db)
    written = phase_bench.write_phase_outputs(result, out_dir, force, dpi)
    if as_json:
        print_json({**result, "written": written})
        return
    click.echo(phase_bench.format_summary(result), nl=False)
    click.echo(f"wrote {', '.join(written.values())}")


@bench.command("holdout")
@click.argument("scan", required=False, type=input_path(dir_okay=False))
@click.option("--methods", default=None,
              help="Methods, comma separated (default: biharmonic, tps, wbp, bp, bp-tv, gmrf, auto).")
@click.option("--every", type=int, default=8, show_default=True, help="Hold out every N-th whole μ-path.")
@click.option("--volts-to-m", type=float, default=None,
              help="Scale of the values to metres (default 350e-9: the shipped scan's z piezo, in volts).")
@click.option("--channel", default="values_V", show_default=True, help="The .npz array of the values.")
@json_option
def bench_holdout_cmd(scan, methods, every, volts_to_m, channel, as_json):
    """A real μ-path scan with whole paths held out: each method's held-out RMS against biharmonic's."""
    r = holdout_check(scan, number_list(methods, str, "--methods") or DEFAULT_METHODS, every,
                      VOLTS_TO_M if volts_to_m is None else volts_to_m, channel,
                      progress=lambda m: click.echo(f"bench holdout: {m}", err=True))
    if as_json:
        print_json(r)
        return
    click.echo(f"{os.path.basename(r['file'])}: {r['n_samples']} samples in {r['n_paths']} paths; every {r['every']}th "
               f"path held out ({r['n_held_paths']} paths, {r['n_held_samples']} samples), predicted from the rest")
    click.echo(f"{'method':16s} {'held-out RMS [nm]':>18s} {'x biharmonic':>13s} {'time [s]':>9s}")
    for row in r["rows"]:
        chose = f"  (chose {row['chose']})" if "chose" in row else ""
        click.echo(f"{row['method']:16s} {row['holdout_rms_m'] * 1e9:18.3f} {row['ratio']:13.3f} {row['wall_s']:9.2f}{chose}")


def _joint_smoothing(text):
    """``--joint-smoothing``: "cv" or a positive number."""
    if text.strip().lower() == "cv":
        return "cv"
    try:
        return float(text)
    except ValueError:
        raise InputError(f"--joint-smoothing must be cv or a positive number, got {text!r}") from None


@bench.command("offsets")
@click.option("--images", multiple=True,
              help="Height maps: directories or files (repeat or comma-separate); default ../shared/data/afm.")
@click.option("--maps", default=None, help="Only these map names (comma-separated, e.g. PTO,sapphire).")
@click.option("--size", "size_px", type=int, default=256, show_default=True, help="Grid N (maps at native N).")
@click.option("--fraction", type=float, default=0.1, show_default=True)
@click.option("--seeds", default="0,1", show_default=True)
@click.option("--offset-rms", "offset_m", default="2nm", callback=length, show_default=True,
              help="Injected per-path offsets, rms.")
@click.option("--slope-rms", "slope_m", default="0.1nm", callback=length, show_default=True,
              help="Injected per-path slopes, rms per pixel.")
@click.option("--method", default="tps", show_default=True, help="Reconstruction method.")
@click.option("--n-outer", type=click.IntRange(min=1), default=None, help="Conjugate-gradient iterations (default 20).")
@click.option("--gate/--no-gate", default=True, show_default=True,
              help="Keep a correction only if held-out paths support it (the library's default).")
@click.option("--estimator", type=click.Choice(["joint", "pairs", "spline"]), default="joint", show_default=True,
              help="Offsets jointly with a thin-plate image by one sparse solve (joint), from overlapping "
                   "path pairs, or by conjugate gradients on a thin-plate fit (spline).")
@click.option("--joint-smoothing", default="cv", show_default=True,
              help="The joint estimator's thin-plate weight: cv (chosen by held-out paths) or a number (0.1 before).")
@json_option
def bench_offsets_cmd(images, maps, size_px, fraction, seeds, offset_m, slope_m, method, n_outer, gate, estimator,
                      joint_smoothing, as_json):
    """Per-path offset correction on real maps: PSNR lost to injected offsets and slopes, and recovered."""
    paths = protect_inputs([p for spec in images for p in number_list(spec, str, "--images")]) if images else None
    result = run_offsets_bench(paths, maps=number_list(maps, str, "--maps"), size=size_px, fraction=fraction,
                               seeds=number_list(seeds, int, "--seeds"), offset_rms_m=offset_m,
                               slope_rms_m_per_px=slope_m, method=method, n_outer=n_outer or N_OUTER, gate=gate,
                               estimator=estimator, joint_smoothing=_joint_smoothing(joint_smoothing),
                               progress=lambda r: click.echo(f"bench offsets: {r['name']} seed {r['seed']}", err=True))
    if as_json:
        print_json(result)
    else:
        click.echo(format_offsets_table(result))
