"""``afmscan tune`` and ``afmscan fgm-study``: the paper's Table I and Fig. 4 (Section V)."""

from __future__ import annotations

import click

from ._app import main, print_json
from .options import force_option, json_option, length, load_stage, model_option, number_list, output_path, time
from .._shared.errors import InputError
from .._shared.fileio import check_output
from .._shared.sweeps import SweepRunner
from ..export.hardware_budget import HardwareConfig
from ..studies.fgm_accuracy import fgm_study
from ..studies.tables import check_table_outputs, table_markdown, write_table_files
from ..studies.tuning import run_tune
from ..units import parse_frequency
from ..viz.fgm_study_figure import plot_fgm_study
from ..viz.tune_figure import plot_tune_table

_weighting_option = click.option(
    "--weighting", type=click.Choice(["inverse-optimal", "output"]), default="inverse-optimal", show_default=True,
    help="State weight: the paper's inverse-optimal Q (eq. 8, the controller's default), or C'C per axis.")
_zeta_option = click.option("--zeta", type=float, default=0.7, show_default=True,
                            help="Inverse-optimal design: damping of the target closed-loop poles.")
_fscale_option = click.option("--freq-scale", type=float, default=1.5, show_default=True,
                              help="Inverse-optimal design: frequency factor of the dominant modes (< 400 Hz).")
_isw_option = click.option("--input-state-weight", default="0", show_default=True,
                           help="Inverse-optimal: weight of the input state in eq. (8): 0 (the paper's "
                                "literal eq. 8), a number, or 'R' (the inverse problem's R = 1).")


def _input_state_weight(text):
    if text == "R":
        return "R"
    try:
        return float(text)
    except ValueError:
        raise InputError(f"--input-state-weight must be 'R' or a number, got {text!r}") from None


@main.command("tune")
@click.option("--horizons", default=None,
              help="Horizons N (comma-separated; default 4,8,12,24: the default tuning's and the paper's).")
@click.option("--weights", default=None,
              help="gamma values of R = gamma I (default 1..10000 for inverse-optimal, with the default tuning's "
                   "1500 and paper-contrast's 30; 0.03..10 for output).")
@_weighting_option
@_zeta_option
@_fscale_option
@_isw_option
@click.option("--amplitude", default="5um", callback=length, show_default=True, help="Step on both axes.")
@click.option("--duration", default="30ms", callback=time, show_default=True, help="Simulated time per case.")
@click.option("--j-max", "j_max", type=int, default=20, show_default=True,
              help="FGM iterations of the implementable controller run beside the exact QP.")
@click.option("--reference", type=click.Choice(["daqp", "fgm"]), default="daqp", show_default=True,
              help="Exact closed loop: DAQP every sample, or the numba loop with FGM J = 1000.")
@click.option("--precondition", "precond", type=click.Choice(["sdp", "jacobi", "ruiz", "axis", "none"]),
              default="sdp", show_default=True, help="Diagonal preconditioner whose kappa is reported.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@model_option
@click.option("--out", type=output_path(file_okay=False), default=None,
              help="Directory for tune-<weighting>.json, .md and .csv (Table I).")
@click.option("--plot", type=output_path(dir_okay=False), default=None,
              help="Figure of settling time and kappa against gamma.")
@click.option("--scheduler", default=None,
              help="dask scheduler address; 'synchronous' runs in-process. Default: a local cluster.")
@click.option("--workers", type=int, default=None,
              help="Workers of the local cluster (default 2; at most the usable cores and the memory budget).")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False), default=None,
              help="Result cache directory (default ~/.cache/afmscan).")
@click.option("--no-cache", is_flag=True, help="Recompute every case (results are still written).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@force_option
@click.option("--json", "as_json", is_flag=True, help="Print Table I as JSON.")
def tune_cmd(horizons, weights, weighting, zeta, freq_scale, input_state_weight, amplitude, duration, j_max,
             reference, precond, seed, model_path, out, plot, scheduler, workers, cache_dir, no_cache, quiet, force,
             as_json):
    """Table I: settling time and kappa(H) over horizons N and weights R = gamma I (Section V)."""
    hs = number_list(horizons, int, "--horizons")
    gs = number_list(weights, float, "--weights")
    if j_max < 1:
        raise InputError("--j-max must be at least 1")
    isw = _input_state_weight(input_state_weight)
    if plot:
        check_output(plot, overwrite=force, name="--plot")
    if out:
        check_table_outputs(out, weighting, overwrite=force)
    model = load_stage(model_path)
    runner = SweepRunner(cache_dir, scheduler, n_workers=workers, progress=not quiet, use_cache=not no_cache)
    res = run_tune(model, hs, gs, weighting, zeta, freq_scale, isw, runner, amplitude_m=amplitude,
                   duration_s=duration, seed=seed, J_max=j_max, reference=reference, precondition=precond)
    files = write_table_files(res, out, model.axis_names, overwrite=force) if out else {}
    if plot:
        plot_tune_table(plot, res["rows"], f"Table I ({weighting} weighting, {amplitude * 1e6:g} um step)",
                        overwrite=force)
        files["plot"] = plot
    res["files"] = files
    if as_json:
        print_json(res)
        return
    click.echo(table_markdown(res["rows"], model.axis_names), nl=False)
    s = res["summary"]
    click.echo(f"kappa grows with N: {s['kappa_increases_with_N']}; falls with gamma: "
               f"{s['kappa_decreases_with_gamma']}")
    for n, b in s["fastest"].items():
        click.echo(f"N = {n}: fastest settling {b['fastest_settle_s'] * 1e3:.2f} ms (slower axis) for gamma in "
                   f"[{b['gamma_range'][0]:g}, {b['gamma_range'][1]:g}]")
    c = res["cache"]
    click.echo(f"{c['computed']} case(s) computed, {c['cached']} from the cache ({c['cache_dir']})")
    for v in files.values():
        click.echo(f"  wrote {v}")


@main.command("fgm-study", short_help="The paper's Fig. 4: FGM error against iterations, float and fixed point.")
@click.option("--word-sizes", default="16,20,24,28,32", show_default=True, help="Fixed-point word sizes (bits).")
@click.option("--iterations", type=int, default=100, show_default=True, help="Largest FGM iteration count J.")
@click.option("--horizon", type=int, default=None, help="Horizon N (default: the default tuning's, 4).")
@click.option("--weights", default=None,
              help="gamma values, one panel each (default 30,1500,5000 for inverse-optimal; 0.06,1 for output).")
@_weighting_option
@_zeta_option
@_fscale_option
@_isw_option
@click.option("--amplitude", default="5um", callback=length, show_default=True,
              help="Step of the closed-loop trajectory the QPs are taken from.")
@click.option("--states", "n_states", type=int, default=25, show_default=True,
              help="QPs sampled from the trajectory.")
@click.option("--window", default="10ms", callback=time, show_default=True,
              help="Sampled part of the trajectory (from the step).")
@click.option("--start", type=click.Choice(["warm", "cold"]), default="warm", show_default=True,
              help="Initial iterate: the loop's warm start or zero.")
@click.option("--scaling", type=click.Choice(["steady-state", "none"]), default="steady-state", show_default=True,
              help="State scaling T of Section V-A.")
@click.option("--precondition", "precond", type=click.Choice(["none", "sdp", "jacobi", "ruiz"]), default="none",
              show_default=True, help="Diagonal preconditioner applied before quantising.")
@click.option("--j-check", type=int, default=20, show_default=True, help="Iterations at which bits are judged.")
@click.option("--tol", type=float, default=1e-3, show_default=True,
              help="Accuracy target ||dU - dU*|| <= tol * du_max.")
@click.option("--clock", default="40MHz", show_default=True, help="FPGA clock of the hardware budget.")
@click.option("--dsp-slices", type=int, default=180, show_default=True, help="DSP slices available (LX150: 180).")
@click.option("--pass-overhead", type=int, default=4, show_default=True,
              help="Cycles of pipeline overhead per sequential MAC pass.")
@click.option("--io-time", default="0us", callback=time, show_default=True,
              help="Converter/I/O time that the 40 us sample must also hold.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@model_option
@click.option("--plot", type=output_path(dir_okay=False), default=None, help="Fig. 4 style figure.")
@force_option
@json_option
def fgm_study_cmd(word_sizes, iterations, horizon, weights, weighting, zeta, freq_scale, input_state_weight,
                  amplitude, n_states, window, start, scaling, precond, j_check, tol, clock, dsp_slices,
                  pass_overhead, io_time, seed, model_path, plot, force, as_json):
    """Fig. 4: FGM error against iterations, float and fixed point, Richter bound, FPGA budget."""
    if plot:
        check_output(plot, overwrite=force, name="--plot")
    hw = HardwareConfig(clock_Hz=parse_frequency(clock), dsp_slices=dsp_slices, pass_overhead_cycles=pass_overhead,
                        io_time_s=io_time)
    out = fgm_study(load_stage(model_path), weighting, number_list(weights, float, "--weights"),
                    horizon, number_list(word_sizes, int, "--word-sizes"), iterations, zeta, freq_scale,
                    _input_state_weight(input_state_weight), amplitude, n_states, window, start, scaling, precond,
                    j_check, tol, hw, seed)
    if plot:
        plot_fgm_study(plot, [(f"N = {out['horizon']}, γ = {p['gamma']:g} ({weighting})", p) for p in out["panels"]],
                       overwrite=force)
        out["plot"] = plot
    if as_json:
        print_json(out)
        return
    Jc = j_check
    for p in out["panels"]:
        a = p["at_J_check"]
        click.echo(f"N = {p['N']}, gamma = {p['gamma']:g}: kappa {p['kappa']:.0f}, {p['n_qps']} QPs, {start} start; "
                   f"max ||dU - dU*|| at J = {Jc}: float {a['float']:.2e} V, Richter bound {a['richter_bound']:.2e} V")
        click.echo("  fixed point: " + ", ".join(f"{w} bits {e:.2e}" + ("" if a["ok"][w] else " (fails)")
                                               for w, e in a["fixed"].items()))
        click.echo(f"  bits needed at J = {Jc}: " + (str(p["bits_needed"]) if p["bits_needed"] else
                                                    f"more than {max(out['word_sizes'])}"))
        c = p["conditioning"]
        click.echo("  kappa by diagonal preconditioner: " + ", ".join(f"{k} {v:.4g}" for k, v in c["kappa"].items())
                   + "; per axis " + ", ".join(f"{k} {v:.4g}" for k, v in c["kappa_axes"].items()))
        ci = c["certified_iterations"]
        click.echo(f"  certified ||dU_J - dU*|| <= {ci['eps']:g} ||dU_0 - dU*|| needs J = {ci['none']} "
                   f"({c['best']}: {ci[c['best']]}; separate constants per axis: {ci['per_axis_worst']})")
    for w, b in out["hardware"].items():
        click.echo(f"hardware {w} bits: {b['macs']} MACs x {b['dsp_per_multiplier']} = {b['dsp_slices']} DSP slices "
                   f"of {b['dsp_available']}; {b['cycles_per_iteration']} cycles/iteration, {b['cycles_sample']} "
                   f"cycles/sample = {b['time_sample_s'] * 1e6:.1f} us at {b['clock_Hz'] / 1e6:g} MHz "
                   f"({'fits' if b['fits_period'] else 'does NOT fit'} {b['sample_period_s'] * 1e6:g} us; "
                   f"up to J = {b['max_J_in_period']})")
    if plot:
        click.echo(f"  wrote {plot}")
