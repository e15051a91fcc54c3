"""The ``afmscan`` command line: a thin layer over the library API.

Every command validates its input at this boundary; a ``ValueError`` (or a missing
file) becomes one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import json
import os
import sys

import click
import numpy as np

from . import __version__
from .jsonutil import json_default as _json_default


class _Main(click.Group):
    """Click group that turns expected errors into one-line messages with exit code 2."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except (ValueError, FileNotFoundError, FileExistsError, IsADirectoryError, PermissionError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            click.echo(f"afmscan: error: {msg}", err=True)
            sys.exit(2)
        except KeyboardInterrupt:
            click.echo("afmscan: interrupted; no partial outputs were kept", err=True)
            sys.exit(130)
        except click.UsageError as exc:    # bad option values: one line, not the usage text
            hint = f" (see 'afmscan {ctx.invoked_subcommand or ''} --help')".replace("  ", " ")
            click.echo(f"afmscan: error: {exc.format_message()}{hint}", err=True)
            sys.exit(2)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except Exception as exc:  # a bug, not bad input: still one line, unless debugging
            if os.environ.get("AFMSCAN_DEBUG"):
                raise
            click.echo(f"afmscan: internal error: {type(exc).__name__}: {exc} "
                       f"(set AFMSCAN_DEBUG=1 for the traceback)", err=True)
            sys.exit(1)




def _print_json(obj):
    click.echo(json.dumps(obj, indent=2, default=_json_default, allow_nan=False))


def _load_stage(model_path):
    from .stage import load_model, npxy100a

    return load_model(model_path) if model_path else npxy100a()


model_option = click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
                            help="Stage model .npz (from 'afmscan model --save' or 'afmscan identify'); "
                                 "default: the built-in NPXY100A.")


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="afmscan")
def main():
    """afmscan: how fast can this stage image this sample, and how good is the image?

    Simulates sub-sampled AFM imaging on an MPC-controlled piezo stage (Braker & Pao)
    and reconstructs the image by compressed sensing.
    """


@main.command("model")
@model_option
@click.option("--json", "as_json", is_flag=True, help="Print the model's facts as JSON.")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Write the frequency-response figure (paper Fig. 1 style) to this file.")
@click.option("--save", type=click.Path(dir_okay=False), default=None,
              help="Write the model (A, B, C, D, Ts, ... as plain arrays) to this .npz file.")
@click.option("--measured", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Measured x-axis FRF (JSON or CSV): report the model's error against it and overlay it on --plot.")
def model_cmd(model_path, as_json, plot, save, measured):
    """Describe the stage model: states, delay, DC gains, resonances, limits."""
    from .stage.truth import truth_plant

    model = _load_stage(model_path)
    facts = model.facts()
    if save:
        from .stage import save_model

        save_model(model, save)
        facts["saved_to"] = save
    meas = {}
    if measured:
        from .stage.frf_io import load_frf, relative_error_stats

        meas["x"] = load_frf(measured)
        facts["x_fit_to_measured_frf"] = relative_error_stats(
            model.axis("x").frequency_response(meas["x"].freqs_Hz), meas["x"].response, meas["x"].freqs_Hz)
    if plot:
        from .viz.stage_figure import plot_stage_frf

        plot_stage_frf(plot, model, truth_plant(model), meas)
        facts["plot"] = plot
    if as_json:
        _print_json(facts)
        return
    click.echo(f"stage model: {facts['n_states']} states, {facts['n_inputs']} inputs, "
               f"Ts = {facts['Ts_s'] * 1e6:.0f} us")
    for name in facts["axes"]:
        fr = facts["first_resonance_Hz"][name]
        click.echo(f"  {name}: order {facts['order'][name]} + delay {model.axis(name).delay_samples} samples, "
                   f"DC gain {facts['dc_gain'][name]:.4f} V/V "
                   f"({facts['dc_gain_m_per_V'][name] * 1e6:.3f} um/V), first resonance "
                   + (f"{fr:.1f} Hz" if fr else "none"))
    click.echo(f"  slew limit du_max = {facts['du_max_V']} V/sample, saturation +-{facts['u_max_V']} V, "
               f"sensor {facts['sensor_m_per_V'] * 1e6:g} um/V")
    if "x_fit_to_measured_frf" in facts:
        e = facts["x_fit_to_measured_frf"]
        click.echo(f"  x axis against the measured FRF: median relative error {e['median_rel_error']:.1%}, "
                   f"max {e['max_rel_error']:.0%} over {e['band_Hz'][0]:g}-{e['band_Hz'][1]:g} Hz")
    for key in ("saved_to", "plot"):
        if key in facts:
            click.echo(f"  wrote {facts[key]}")


@main.command("identify")
@click.argument("frf_file", required=False, type=click.Path(dir_okay=False))
@click.option("--simulate", is_flag=True,
              help="Measure the FRF first by swept sines on the truth plant of the stage model.")
@click.option("--axis", default="x", show_default=True,
              help="Name of the identified axis; with --simulate, the axis that is swept.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the truth plant's drift and noise.")
@model_option
@click.option("--order", default=None,
              help="Order of the delay-free part, or 'auto' (from the Hankel singular values). "
                   "Default 12; with --simulate the stage model's order of that axis.")
@click.option("--delay", type=int, default=None,
              help="Known input delay in samples (default 10, the paper's n_d; with --simulate the "
                   "stage model's). The delay-free part is strictly proper (D = 0).")
@click.option("--channel", default="G_uz2stage", show_default=True, help="Channel of a JSON FRF file.")
@click.option("--ts", default=None, help="Sample period if the FRF file has none (CSV), e.g. 40us. Default 40us.")
@click.option("--f-min", default="10Hz", show_default=True, help="Lower end of the fit and error band.")
@click.option("--f-max", default="5kHz", show_default=True, help="Upper end of the fit and error band.")
@click.option("--no-refine", is_flag=True, help="Plain ERA: skip the least-squares refinement.")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Write the fit figure (measured vs model, poles and zeros, error) to this file.")
@click.option("--out", type=click.Path(dir_okay=False), default=None,
              help="Write the identified model (.npz, readable by --model of every command).")
@click.option("--merge", type=click.Path(dir_okay=False), default=None,
              help="Model .npz to which the identified axis is added (or in which it replaces the "
                   "axis of the same name); the result goes to --out.")
@click.option("--save-frf", type=click.Path(dir_okay=False), default=None,
              help="Write the FRF used (e.g. the simulated sweep) to this .json or .csv file.")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
def identify_cmd(frf_file, simulate, axis, seed, model_path, order, delay, channel, ts, f_min, f_max,
                 no_refine, plot, out, merge, save_frf, as_json):
    """Identify a stage axis from its FRF: delay removal, ERA, refinement (paper Section II).

    FRF_FILE is a measured FRF (the JSON layout of the shared data or a freq_Hz,re,im CSV);
    or give --simulate to measure one by swept sines on the simulated truth plant first.
    """
    from .stage import load_model
    from .stage.frf_io import MeasuredFRF, load_frf
    from .stage.frf_io import save_frf as write_frf
    from .stage.ident import compare_resonances, identify_axis, swept_sine_frf, with_axis
    from .stage.truth import truth_plant
    from .units import parse_frequency, parse_time

    if simulate == bool(frf_file):
        raise ValueError("give either an FRF file or --simulate (not both)")
    if merge and not out:
        raise ValueError("--merge needs --out (the file to write the merged model to)")
    band = (parse_frequency(f_min), parse_frequency(f_max))
    if order is not None and order != "auto":
        try:
            order = int(order)
        except ValueError:
            raise ValueError(f"--order must be a positive integer or 'auto', got {order!r}") from None
    base = _load_stage(model_path)
    truth = sweep = ref = None
    if simulate:
        ref = base.axis(axis)
        truth = truth_plant(base)
        sweep = swept_sine_frf(truth, axis=axis, seed=seed)
        frf = sweep.frf
        order = ref.order if order is None else order
        delay = ref.delay_samples if delay is None else delay
        source = {"simulated": True, "axis": axis, "seed": seed,
                  "n_frequencies": int(frf.freqs_Hz.size), "f_min_Hz": float(frf.freqs_Hz[0]),
                  "f_max_Hz": float(frf.freqs_Hz[-1]), "duration_s": sweep.duration_s,
                  "max_du_V": sweep.max_du_V, "max_u_V": sweep.max_u_V,
                  "du_max_V": truth.config.du_max_V, "u_max_V": truth.config.u_max_V}
    else:
        frf = load_frf(frf_file, channel)
        Ts_file = frf.Ts_s
        Ts = parse_time(ts) if ts else (Ts_file if Ts_file else 40e-6)
        frf = MeasuredFRF(frf.freqs_Hz, frf.response, Ts, frf.channel)
        order = 12 if order is None else order
        delay = 10 if delay is None else delay
        source = {"simulated": False, "file": frf_file, "channel": channel,
                  "Ts_from": "file" if (Ts_file and not ts) else ("--ts" if ts else "default 40 us")}
    ident = identify_axis(frf, order, delay, name=axis, band_Hz=band, refine=not no_refine)
    res = ident.summary()
    res["source"] = source
    if ref is not None:
        res["resonances"] = compare_resonances(ident.axis, ref)
        errs = [r["rel_error"] for r in res["resonances"] if r["rel_error"] is not None]
        res["max_resonance_rel_error"] = max(errs) if errs else None
    if save_frf:
        write_frf(frf, save_frf)
        res["frf_saved_to"] = save_frf
    single = ident.stage_model(base.du_max_V, base.u_max_V, base.sensor_m_per_V)
    stage = with_axis(load_model(merge), ident.axis) if merge else single
    if out:
        from .stage import save_model

        save_model(stage, out)
        res["saved_to"] = out
        res["saved_axes"] = list(stage.axis_names)
    if plot:
        from .viz.stage_figure import plot_stage_frf

        plot_stage_frf(plot, single, truth, {axis: frf}, error_band_Hz=band,
                       model_label="identified model")
        res["plot"] = plot
    if as_json:
        _print_json(res)
        return
    click.echo(f"identified {axis} axis: order {res['order']} + delay {res['delay_samples']} samples, "
               f"Ts = {res['Ts_s'] * 1e6:g} us, from "
               + (f"a simulated swept sine ({source['n_frequencies']} frequencies, "
                  f"{source['duration_s']:.1f} s, |du| <= {source['max_du_V']:.3f} V/sample)"
                  if simulate else frf_file))
    click.echo(f"  relative error over {band[0]:g}-{band[1]:g} Hz ({res['n_points']} points): "
               f"median {100 * res['median_rel_error']:.2f} %, max {100 * res['max_rel_error']:.1f} %"
               f"  (ERA alone: median {100 * res['era_median_rel_error']:.2f} %)")
    click.echo(f"  DC gain {res['dc_gain']:.4f} V/V, max |pole| {res['max_pole_magnitude']:.5f}")
    click.echo("  modes: " + ", ".join(
        f"{m['frequency_Hz']:.1f} Hz" + (" (real)" if m["damping"] >= 0.999999 else f" zeta {m['damping']:.3f}")
        for m in res["modes"]))
    sv = np.asarray(res["singular_values"])
    click.echo("  Hankel singular values / s1: " + " ".join(f"{v:.3g}" for v in sv[:2 * res['order'] + 2] / sv[0])
               + f"  (suggested order {res['suggested_order']})")
    if "resonances" in res:
        for r in res["resonances"]:
            click.echo(f"  resonance {r['reference_Hz']:.1f} Hz (model) -> {r['identified_Hz']:.1f} Hz "
                       f"({100 * r['rel_error']:.2f} %)" if r["identified_Hz"] else
                       f"  resonance {r['reference_Hz']:.1f} Hz (model) -> not found")
    for key in ("frf_saved_to", "saved_to", "plot"):
        if key in res:
            click.echo(f"  wrote {res[key]}")


def _unit_callback(parser_name):
    """A click callback that parses a value with units (``afmscan.units.<parser_name>``)."""
    def callback(ctx, param, value):
        from . import units

        try:
            return None if value is None else getattr(units, parser_name)(value)
        except ValueError as exc:
            raise click.BadParameter(str(exc)) from None
    return callback


def _mpc_config(horizon, gamma, j_max, weighting="inverse-optimal"):
    from .control import MPCConfig

    if gamma is None:
        gamma = MPCConfig.gamma if weighting == "inverse-optimal" else 0.06
    return MPCConfig(horizon=horizon, weighting=weighting, gamma=gamma, J_max=j_max)


_length = _unit_callback("parse_length")


_time = _unit_callback("parse_time")


@main.command("step")
@click.option("--amplitude", default="8um", callback=_length, show_default=True,
              help="Step size (e.g. 5um, 7.465um).")
@click.option("--controller", type=click.Choice(["mpc", "linear"]), default="mpc", show_default=True,
              help="FGM-solved MPC or the saturated linear law of eq. (7).")
@click.option("--axis", "axis_sel", type=click.Choice(["x", "y", "both"]), default="both", show_default=True)
@click.option("--duration", default="30ms", callback=_time, show_default=True, help="Simulated time.")
@click.option("--horizon", type=int, default=12, show_default=True, help="MPC horizon N.")
@click.option("--weighting", type=click.Choice(["inverse-optimal", "output"]), default="inverse-optimal",
              show_default=True, help="State weight: the paper's inverse-optimal Q, or C'C on the output.")
@click.option("--gamma", type=float, default=None,
              help="R = gamma I (default 30 for inverse-optimal, 0.06 for output).")
@click.option("--j-max", "j_max", type=int, default=20, show_default=True, help="FGM iterations.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of noise and drift.")
@model_option
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Figure of output, u and du against time (paper Figs. 5-7), both controllers.")
@click.option("--save-qp", type=click.Path(dir_okay=False), default=None,
              help="Write every sample's QP (H, Phi, du_max, J_max, xi_e, U0, U) to this .npz.")
@click.option("--sweep", default=None,
              help="Comma-separated step sizes (e.g. 0.5um,2um,5um,8um): run both controllers on each "
                   "and report the thresholds where constraints start to matter.")
@click.option("--json", "as_json", is_flag=True, help="Print the figures of merit as JSON.")
def step_cmd(amplitude, controller, axis_sel, duration, horizon, weighting, gamma, j_max, seed, model_path, plot,
             save_qp, sweep, as_json):
    """Simulate a setpoint step on the truth plant under MPC or the saturated linear law."""
    from .control import design_controller
    from .sim.step import step_report, step_response
    from .stage.truth import truth_plant

    model = _load_stage(model_path)
    ctrl = design_controller(model, _mpc_config(horizon, gamma, j_max, weighting))
    truth = truth_plant(model)
    axes = model.axis_names if axis_sel == "both" else (axis_sel,)
    if sweep:
        from .sim.thresholds import step_sweep
        from .units import parse_length

        amps = [parse_length(a) for a in sweep.split(",") if a.strip()]
        out = step_sweep(ctrl, truth, amps, axes, duration, seed)
        if as_json:
            _print_json(out)
            return
        ms = lambda t: "never" if t is None else f"{t * 1e3:.2f}"  # noqa: E731
        click.echo("step [um]  MPC 1% settle [ms] per axis   linear 1% settle [ms]   linear stable")
        for row in out["rows"]:
            m_, l_ = row["mpc"]["settle_time_s"], row["linear"]["settle_time_s"]
            click.echo(f"{row['amplitude_m'] * 1e6:9.3f}  {' / '.join(ms(m_[a]) for a in axes):26s}"
                       f"{' / '.join(ms(l_[a]) for a in axes):24s}{row['linear']['stable']}")
        fails = out["linear_fails_from_m"]
        click.echo(f"constraints inactive (MPC = linear law) below {out['inactive_threshold_m'] * 1e6:.3f} um; "
                   f"saturated linear law fails from "
                   + ("-" if fails is None else f"{fails * 1e6:g} um") + " while the MPC settles")
        return
    res = step_response(ctrl, truth, amplitude, axes, duration, controller, seed,
                        log_qp=bool(save_qp) and controller == "mpc")
    report = step_report(res, ctrl, amplitude, axes, noise_m_rms=truth.config.sensor_noise_m_rms)
    if save_qp:
        from .sim.qp_log import save_qp_log

        save_qp_log(save_qp, ctrl, res)
        report["qp_log"] = save_qp
    if plot:
        from .viz.step_figure import plot_step

        other = "linear" if controller == "mpc" else "mpc"
        res_other = step_response(ctrl, truth, amplitude, axes, duration, other, seed)
        label = {"mpc": "MPC (FGM, J=%d)" % j_max, "linear": "saturated linear law"}
        plot_step(plot, {label[controller]: res, label[other]: res_other}, amplitude, axes, model.du_max_V)
        report["plot"] = plot
    if as_json:
        _print_json(report)
        return

    def fmt(t):
        return "never" if t is None else f"{t * 1e3:.2f} ms"

    click.echo(f"{controller} step of {amplitude * 1e6:g} um on {', '.join(axes)} "
               f"(kappa(H) = {report['kappa']:.0f}): {'stable' if report['stable'] else 'NOT stable'}")
    for a in axes:
        click.echo(f"  {a}: settles (1 %) {fmt(report['settle_time_s'][a])}, (20 nm) "
                   f"{fmt(report['settle_time_abs_s'][a])}, overshoot {report['overshoot'][a]:.1%}, "
                   f"peak du {report['peak_du_V'][a]:.3f} V")
    click.echo(f"  constraints active in {report['constraint_active_fraction']:.1%} of samples")
    if report["relative_band_below_noise"]:
        click.echo("  note: the 1 % band is narrower than 3x the sensor noise; read the 20 nm figure")


_shape = _unit_callback("parse_shape")


_frequency = _unit_callback("parse_frequency")


def _plan_options(f):
    for opt in reversed([
        click.option("--shape", default="512x512", callback=_shape, show_default=True, help="Pixels, ROWSxCOLS."),
        click.option("--size", default="5um", callback=_length, show_default=True, help="Image width."),
        click.option("--pattern", type=click.Choice(["random", "mupath", "lines", "raster"]), default="mupath",
                     show_default=True),
        click.option("--fraction", type=float, default=0.1, show_default=True, help="Sampled fraction."),
        click.option("--mupath-length", default="500nm", callback=_length, show_default=True),
        click.option("--ordering", type=click.Choice(["best", "serpentine", "greedy", "greedy+2opt"]),
                     default="best", show_default=True),
        click.option("--line-rate", default="1Hz", callback=_frequency, show_default=True,
                     help="Raster line rate that sets the μ-path scan speed (2 x width x rate)."),
        click.option("--seed", type=int, default=0, show_default=True),
    ]):
        f = opt(f)
    return f


def _make_plan(shape, size, pattern, fraction, mupath_length, ordering, seed):
    from .plan.planner import plan_scan

    if not (0 < fraction <= 1):
        raise ValueError(f"--fraction must be in (0, 1], got {fraction:g}")
    if not all(s > 0 for s in np.atleast_1d(size)):
        raise ValueError("--size must be a positive length")
    return plan_scan(shape, size, pattern, fraction, seed, mupath_length, ordering)


@main.command("plan")
@_plan_options
@model_option
@click.option("--save", type=click.Path(dir_okay=False), default=None, help="Write the ordered targets as CSV.")
@click.option("--force", is_flag=True, help="Overwrite --save if it exists.")
@click.option("--json", "as_json", is_flag=True)
def plan_cmd(shape, size, pattern, fraction, mupath_length, ordering, line_rate, seed, model_path, save,
             force, as_json):
    """Plan a sub-sampled scan: targets, visit order, travel and predicted time per state."""
    from dataclasses import replace

    from .control import design_controller
    from .plan.planner import save_plan_csv
    from .sim.predict import predict_times
    from .sim.raster import raster_time_s
    from .sim.scan import ScanTiming
    from .stage.truth import truth_plant

    plan = _make_plan(shape, size, pattern, fraction, mupath_length, ordering, seed)
    model = _load_stage(model_path)
    ctrl = design_controller(model)
    timing = replace(ScanTiming(), line_rate_Hz=line_rate)
    out = plan.summary()
    out["times_s"] = predict_times(plan, ctrl, truth_plant(model), timing)
    out["raster_time_s"] = raster_time_s(shape[0], line_rate)
    out["speed_up"] = out["raster_time_s"] / out["times_s"]["total"]
    out["line_rate_Hz"] = line_rate
    if save:
        save_plan_csv(plan, save, force)
        out["saved_to"] = save
    if as_json:
        _print_json(out)
        return
    click.echo(f"{pattern} plan on {shape[0]}x{shape[1]} px over {size * 1e6:g} um: {out['n_targets']} targets, "
               f"fraction {out['fraction']:.4f}, travel {out['travel_m'] * 1e6:.1f} um ({out['ordering']})")
    click.echo("  travel by ordering: " + ", ".join(f"{k} {v * 1e6:.1f} um" for k, v in out["travel_by_ordering_m"].items()))
    click.echo("  predicted: " + ", ".join(f"{k} {v:.2f} s" for k, v in out["times_s"].items())
               + f"; raster at {line_rate:g} Hz {out['raster_time_s']:.0f} s (x{out['speed_up']:.1f})")


@main.command("scan")
@click.option("--specimen", required=True, type=click.Path(dir_okay=False),
              help="Height map (.npy metres, .png/.tif, .gwy, .gsf, .mi, .nid).")
@_plan_options
@click.option("--z-range", default=None, callback=_length, help="Height range of an 8/16-bit image (PNG/TIFF).")
@click.option("--controller", type=click.Choice(["mpc", "linear"]), default="mpc", show_default=True)
@model_option
@click.option("--samples", type=click.Path(dir_okay=False), default=None,
              help="Write the measured samples (with actual positions) as CSV.")
@click.option("--force", is_flag=True, help="Overwrite --samples if it exists.")
@click.option("--progress/--no-progress", default=True, show_default=True, help="Progress bar on stderr.")
@click.option("--json", "as_json", is_flag=True)
def scan_cmd(specimen, shape, size, pattern, fraction, mupath_length, ordering, line_rate, seed, z_range,
             controller, model_path, samples, force, progress, as_json):
    """Simulate the sub-sampled scan of a specimen on the closed-loop stage."""
    import time
    from dataclasses import replace

    from .control import design_controller
    from .io.specimen import read_specimen
    from .sim.raster import raster_time_s
    from .sim.samples_csv import write_samples_csv
    from .sim.scan import ScanTiming, simulate_scan
    from .stage.truth import truth_plant

    if samples and os.path.exists(samples) and not force:
        raise ValueError(f"{samples} exists; use --force to overwrite it")
    spec = read_specimen(specimen, size_m=size, z_range_m=z_range)
    spec = spec.resampled(shape)
    plan = _make_plan(shape, (spec.x_size_m, spec.y_size_m), pattern, fraction, mupath_length, ordering, seed)
    model = _load_stage(model_path)
    ctrl = design_controller(model)
    timing = replace(ScanTiming(), line_rate_Hz=line_rate)
    t0 = time.perf_counter()
    res = simulate_scan(plan, spec.z_m, ctrl, truth_plant(model), timing, controller, seed,
                        progress=progress and not as_json)
    wall = time.perf_counter() - t0
    raster = raster_time_s(shape[0], line_rate)
    out = {**plan.summary(), "specimen": specimen, "controller": controller, "times_s": res.times_s,
           "time_shares": {k: v / res.times_s["total"] for k, v in res.times_s.items() if k != "total"},
           "raster_time_s": raster, "speed_up": raster / res.times_s["total"], "line_rate_Hz": line_rate,
           "n_samples": int(len(res.samples["row"])), "lost_targets": res.lost_targets.tolist(),
           "stats": res.stats, "wall_time_s": wall}
    if samples:
        write_samples_csv(samples, res.samples, force)
        out["samples_csv"] = samples
    if as_json:
        _print_json(out)
        return
    t = res.times_s
    click.echo(f"scanned {plan.n_targets} {pattern} targets ({out['fraction']:.1%} of {shape[0]}x{shape[1]} px) "
               f"in {t['total']:.2f} s simulated ({wall:.1f} s wall)")
    click.echo("  " + ", ".join(f"{k} {t[k]:.2f} s ({out['time_shares'][k]:.0%})" for k in out["time_shares"]))
    click.echo(f"  raster at {line_rate:g} Hz: {raster:.0f} s -> speed-up x{out['speed_up']:.1f}; "
               f"lost targets: {len(res.lost_targets)}")


@main.command("image")
@click.argument("specimen", type=click.Path(dir_okay=False))
@click.option("--size", default=None, callback=_length,
              help="Image width where the file has no physical size (PNG/TIFF/NPY; default 5um).")
@click.option("--z-range", default=None, callback=_length,
              help="Height range of an 8/16-bit PNG/TIFF (default 100nm).")
@click.option("--pattern", type=click.Choice(["mupath", "random", "lines", "raster"]), default="mupath",
              show_default=True)
@click.option("--fraction", type=float, default=0.1, show_default=True, help="Sampled fraction.")
@click.option("--controller", type=click.Choice(["mpc", "linear"]), default="mpc", show_default=True)
@click.option("--recon", default=None, help="Reconstruction method (default: the library's; see "
                                             "'afmscan reconstruct --help').")
@click.option("--line-rate", default="1Hz", callback=_frequency, show_default=True,
              help="Raster line rate: sets the μ-path scan speed and the reference raster time.")
@click.option("--shape", default=None, callback=_shape, help="Simulate on this pixel grid (default: the file's).")
@click.option("--level", "levelling", type=click.Choice(["plane", "plane+rows", "none"]), default="plane",
              show_default=True, help="Levelling before the scan; plane+rows adds Gwyddion's median-of-rows "
                                      "alignment for raw data with line offsets (it distorts 50 %-duty gratings).")
@click.option("--seed", type=int, default=0, show_default=True)
@model_option
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Output folder (default afmscan-out/<specimen name>/).")
@click.option("--rrd", "rrd_path", type=click.Path(dir_okay=False), default=None,
              help="Also copy the Rerun recording here (it is always written as OUT/run.rrd).")
@click.option("--no-rrd", is_flag=True, help="Do not write a Rerun recording.")
@click.option("--spawn", is_flag=True, help="Open the Rerun viewer (needs a display).")
@click.option("--no-raster", is_flag=True, help="Skip the equal-time raster.")
@click.option("--force", is_flag=True, help="Replace an existing output folder.")
@click.option("--progress/--no-progress", default=True, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
def image_cmd(specimen, size, z_range, pattern, fraction, controller, recon, line_rate, shape, levelling, seed,
              model_path, out_dir, rrd_path, no_rrd, spawn, no_raster, force, progress, as_json):
    """Image SPECIMEN by sub-sampling on the simulated stage: plan, scan, reconstruct, compare."""
    from .imaging import image_specimen, write_outputs
    from .io.specimen import read_specimen
    from .recon.api import DEFAULT_METHOD, get_method

    recon = recon or DEFAULT_METHOD
    get_method(recon)                                   # fail early on a bad name
    if pattern != "raster" and not (0 < fraction <= 1):
        raise ValueError(f"--fraction must be in (0, 1], got {fraction:g}")
    stem = os.path.splitext(os.path.basename(specimen))[0] or "specimen"
    out_dir = out_dir or os.path.join("afmscan-out", stem)
    if os.path.exists(out_dir) and not force:
        raise ValueError(f"output folder {out_dir} exists; use --force to replace it")
    spec = read_specimen(specimen, size_m=size, z_range_m=z_range)
    run = image_specimen(spec, pattern, fraction, controller, recon, line_rate, seed, shape,
                         _load_stage(model_path), equal_time_raster=not no_raster, levelling=levelling,
                         progress=progress and not as_json)
    written = write_outputs(run, out_dir, rrd=not no_rrd, rrd_path=rrd_path, force=force, spawn=spawn)
    if as_json:
        _print_json({**run.report, "out_dir": os.path.abspath(out_dir)})
        return
    r = run.report
    t = r["times_s"]
    rc = r["reconstruction"]
    click.echo(f"{stem}: {r['sampling']['pattern']} {r['sampling']['fraction']:.1%} of "
               f"{r['specimen']['shape'][0]}x{r['specimen']['shape'][1]} px over "
               f"{r['specimen']['size_m'][0] * 1e6:.3g} um, {r['sampling']['n_targets']} targets")
    click.echo(f"  time {t['total']:.2f} s (" + ", ".join(f"{k} {t[k]:.2f}" for k in
                                                          ("move", "engage", "prescan", "scan", "tipup"))
               + f"); full raster {r['raster_time_s']:.0f} s -> x{r['speed_up']:.1f}")
    click.echo(f"  reconstruction ({rc['method']}): PSNR {rc['psnr_db']:.2f} dB, SSIM {rc['ssim']:.3f}")
    et = r["equal_time_raster"]
    if et:
        click.echo(f"  raster in the same time ({et['line_rate_Hz']:.2f} Hz): PSNR {et['psnr_db']:.2f} dB, "
                   f"SSIM {et['ssim']:.3f}")
    if r["lost_targets"]:
        click.echo(f"  WARNING: {len(r['lost_targets'])} targets never settled and were not measured")
    click.echo(f"  wrote {os.path.abspath(out_dir)}/ ({', '.join(sorted(k for k in written if '.' in k))})")
    if "viewer" in written:
        click.echo(f"  {written['viewer']}")


@main.group("bench")
def bench():
    """Benchmarks that print figures (ratios against peers measured in the same run)."""


@bench.command("control")
@model_option
@click.option("--blocks", type=int, default=100, show_default=True,
              help="Timed closed-loop blocks of --block samples.")
@click.option("--block", type=int, default=1000, show_default=True)
@click.option("--cvxpy-qps", type=int, default=200, show_default=True, help="QPs solved by CVXPY.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print the figures as JSON.")
def bench_control_cmd(model_path, blocks, block, cvxpy_qps, seed, as_json):
    """Closed-loop sample cost; FGM against DAQP, OSQP and CVXPY on the same QPs."""
    from .bench.control_bench import bench_control

    if blocks < 1 or block < 1 or cvxpy_qps < 1:
        raise ValueError("--blocks, --block and --cvxpy-qps must be positive")
    model = _load_stage(model_path)
    r = bench_control(model, seed=seed, block=block, n_blocks=blocks, n_cvxpy=cvxpy_qps,
                      progress=lambda msg: click.echo(f"bench control: {msg}", err=True))
    if as_json:
        _print_json(r)
        return
    click.echo(f"closed-loop sample (MPC, FGM J={r['J_max']}): median {r['closed_loop_sample_us']:.2f} us, "
               f"p99 {r['closed_loop_sample_p99_us']:.2f} us ({r['real_time_factor']:.1f}x real time); "
               f"linear law {r['closed_loop_linear_sample_us']:.2f} us")
    click.echo(f"per QP ({r['n_qp']} QPs of {r['qp_size']} variables, {r['qp_active_fraction']:.0%} with "
               f"active bounds, kappa {r['kappa']:.0f}):")
    click.echo(f"  FGM in loop {r['fgm_solve_us']:.2f} us (two axis blocks {r['fgm_two_axis_blocks_solve_us']:.2f} us, "
               f"per Python call {r['fgm_python_call_us']:.2f} us), max rel. error {r['fgm_error_vs_exact']:.2e}")
    for name in ("daqp", "osqp", "cvxpy"):
        ratio = r[f"{name}_over_fgm"] if name != "daqp" else r["daqp_over_fgm_blocks"]
        err = "exact reference" if name == "daqp" else f"max rel. error {r[name + '_error_vs_exact']:.2e}"
        click.echo(f"  {name.upper():5s} {r[name + '_solve_us']:9.2f} us  ({ratio:.1f}x the FGM), {err}")
    for k, v in r["targets"].items():
        click.echo(f"  target {k}: {'PASS' if v else 'MISS'}")


@bench.command("scan")
@model_option
@click.option("--pattern", type=click.Choice(["random", "mupath", "lines"]), default="mupath", show_default=True)
@click.option("--fraction", type=float, default=0.1, show_default=True)
@click.option("--line-rate", default="1Hz", callback=_frequency, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--json", "as_json", is_flag=True)
def bench_scan_cmd(model_path, pattern, fraction, line_rate, seed, as_json):
    """The hardware μ-path case (512 px, 5 um, 10 %, 1 Hz): breakdown, speed-up, wall time."""
    from .bench.scan_bench import bench_scan

    r = bench_scan(_load_stage(model_path), fraction=fraction, line_rate_Hz=line_rate, seed=seed, pattern=pattern)
    if as_json:
        _print_json(r)
        return
    t = r["times_s"]
    click.echo(f"{r['case']}: {r['n_targets']} targets, ordering {r['ordering']}, travel {r['travel_m'] * 1e6:.0f} um")
    click.echo("  " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))
    click.echo(f"  raster {r['raster_time_s']:.0f} s -> x{r['speed_up']:.1f}; the instrument: {r['hardware_total_s']:.0f} s "
               f"vs {r['hardware_raster_s']:.0f} s (simulated/instrument = {r['vs_hardware']:.2f})")
    click.echo(f"  wall time: plan {r['plan_wall_s']:.1f} s, simulation {r['simulation_wall_s']:.1f} s")
    for k, v in r["targets"].items():
        click.echo(f"  target {k}: {'PASS' if v else 'MISS'}")


def _recon_shape(text):
    """``"512x512"`` or ``"512"`` -> (rows, cols), at least 2 x 2; one-line ValueError."""
    from .units import parse_shape

    try:
        dims = parse_shape(text)
    except ValueError:
        raise ValueError(f"cannot read --shape {text!r}; write ROWSxCOLS, e.g. 512x512") from None
    if min(dims) < 2:
        raise ValueError(f"cannot use --shape {text!r}: an image needs at least 2 x 2 pixels")
    return dims


def _recon_list(text, kind, name):
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise ValueError(f"{name} is empty")
    if kind is str:
        return items
    try:
        return [kind(t) for t in items]
    except ValueError:
        raise ValueError(f"cannot read {name} {text!r}; write comma-separated numbers") from None


@main.command("reconstruct")
@click.argument("samples", type=click.Path(dir_okay=False))
@click.option("--shape", default=None,
              help="Output pixels ROWSxCOLS (e.g. 512x512); required for CSV, default the mask's for NPZ.")
@click.option("--method", default=None, help="Reconstruction method (default auto); see --list-methods.")
@click.option("--out", "out", required=False, type=click.Path(dir_okay=False),
              help="Output image: .npy (metres), .png, .gwy or .gsf.")
@click.option("--pixel-size", default=None, callback=_length,
              help="Pixel size (e.g. 10nm): PNG scale bar; required for .gwy/.gsf.")
@click.option("--lam", type=float, default=None,
              help="Regularisation weight as a fraction of the height range (default: noise / range).")
@click.option("--noise", default=None, callback=_length, help="Known height noise (e.g. 0.2nm).")
@click.option("--force", is_flag=True, help="Overwrite --out if it exists.")
@click.option("--list-methods", is_flag=True, help="List the methods and exit.")
@click.option("--json", "as_json", is_flag=True, help="Print the facts as JSON.")
def reconstruct_cmd(samples, shape, method, out, pixel_size, lam, noise, force, list_methods, as_json):
    """Rebuild a full image from sub-sampled heights.

    SAMPLES is a CSV with columns row, col (pixel units, fractional allowed) and height
    (metres); other columns are ignored. Or an .npz with 'mask' (bool HxW) and 'values'
    (HxW, or 1-D in row-major mask order).
    """
    import time

    from .io.writers import WRITERS, write_image
    from .recon import DEFAULT_METHOD, METHODS, read_samples, reconstruct, sample_set

    if list_methods:
        for name, (_, _, desc) in METHODS.items():
            click.echo(f"{name:<11} {desc}")
        return
    method = method or DEFAULT_METHOD
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    if not out:
        raise ValueError("give the output file with --out FILE.npy|.png|.gwy|.gsf")
    ext = os.path.splitext(out)[1].lower()
    if ext not in WRITERS:
        raise ValueError(f"cannot write {out}: use a .npy, .png, .gwy or .gsf file name")
    if ext in (".gwy", ".gsf") and pixel_size is None:
        raise ValueError(f"{ext} files store the physical size: give --pixel-size (e.g. 10nm)")
    if os.path.exists(out) and not force:
        raise ValueError(f"{out} exists; use --force to overwrite it")
    values, rows, cols, file_shape = read_samples(samples)
    if shape is not None:
        shape = _recon_shape(shape)
        if file_shape is not None and tuple(file_shape) != tuple(shape):
            raise ValueError(f"--shape {shape[0]}x{shape[1]} differs from the mask's "
                             f"{file_shape[0]}x{file_shape[1]} in {samples}")
    elif file_shape is not None:
        shape = tuple(file_shape)
    else:
        raise ValueError("give the output size with --shape ROWSxCOLS (e.g. 512x512)")
    s = sample_set(values, rows, cols, shape)       # checks NaN and bounds
    params = {}
    if method == "auto" and lam is not None:
        raise ValueError("--lam does not apply to auto (it chooses λ from held-out samples)")
    if method not in ("biharmonic", "linear"):
        if lam is not None:
            params["lam"] = lam
        if noise is not None:
            params["noise_m"] = noise
    elif lam is not None or noise is not None:
        raise ValueError(f"--lam and --noise do not apply to the {method} baseline")
    t0 = time.perf_counter()
    res = reconstruct(values, rows, cols, shape, method=method, return_info=True, **params)
    z = res.image
    dt = time.perf_counter() - t0
    write_image(out, z, pixel_size_m=pixel_size,
                title=f"{os.path.basename(samples)} ({method})", overwrite=force)
    facts = {"samples": samples, "n_samples": int(len(values)), "n_pixels_measured": int(s.index.size),
             "fraction": s.index.size / (shape[0] * shape[1]), "shape": list(shape), "method": method,
             "time_s": dt, "out": out, "height_range_m": float(np.ptp(z)),
             **({"choice": res.summary()} if method == "auto" else {})}
    if as_json:
        _print_json(facts)
        return
    chose = f" (chose {res.method}, held-out RMS {res.holdout_rms_m * 1e9:.3g} nm)" if method == "auto" else ""
    click.echo(f"reconstructed {shape[0]}x{shape[1]} from {facts['n_samples']} samples "
               f"({facts['fraction']:.1%} of the pixels) with {method}{chose} in {dt:.2f} s; wrote {out}")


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
              type=click.Path(file_okay=False), help="Directory for the CSV, JSON, Markdown and figures.")
@click.option("--scheduler", default=None,
              help="dask scheduler ADDRESS, or 'synchronous' to run in this process "
                   "(default: a local cluster of --workers processes, 1 thread each).")
@click.option("--workers", type=int, default=2, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--force", is_flag=True, help="Overwrite existing result files in --out.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary and rows as JSON.")
def bench_recon_cmd(images, fractions, patterns, methods, sizes, mupath_px, out_dir, scheduler, workers,
                    seed, force, as_json):
    """Reconstruction quality and time: CS methods against biharmonic and linear baselines."""
    from .bench.recon_bench import (default_image_paths, discover_images, format_summary,
                                    run_recon_bench, write_outputs, result_to_json)

    paths = [p for spec in images for p in str(spec).split(",") if p.strip()] if images \
        else default_image_paths()
    if not paths:
        raise ValueError("no images found (../shared/data/afm, samples/): pass --images DIR or FILES")
    files = discover_images(paths)
    if mupath_px is not None and mupath_px < 1:
        raise ValueError(f"--mupath-px must be >= 1, got {mupath_px}")
    names = ["results.csv", "results.json", "results.md", "quality_vs_fraction.png", "examples.png"]
    if not force and any(os.path.exists(os.path.join(out_dir, n)) for n in names):
        raise ValueError(f"{out_dir} already holds benchmark results; use --force to overwrite them")
    step = {"next": 0}

    def progress(done, total):
        if done >= step["next"] or done == total:
            click.echo(f"bench recon: {done}/{total} cases", err=True)
            step["next"] = done + max(1, total // 10)

    result = run_recon_bench(
        files, fractions=_recon_list(fractions, float, "--fractions"),
        patterns=_recon_list(patterns, str, "--patterns"),
        methods=_recon_list(methods, str, "--methods") if methods else None,
        sizes=_recon_list(sizes, int, "--sizes"), mupath_px=mupath_px, seed=seed, scheduler=scheduler,
        workers=workers, progress=progress)
    written = write_outputs(result, out_dir, overwrite=force)
    if as_json:
        _print_json({**result_to_json(result), "written": [str(p) for p in written]})
        return
    click.echo(format_summary(result))
    click.echo(f"wrote {', '.join(str(p) for p in written)}")


@main.command("sample")
@click.option("--kind", type=click.Choice(["grating", "lines", "dna", "particles"]), default="grating",
              show_default=True, help="CS-20NG-like hole grating (500 nm pitch, 20 nm deep), line grating "
                                      "(1 um pitch, 20 nm), DNA-like strands (2 nm high), spherical-cap particles.")
@click.option("--shape", default="512x512", callback=_shape, show_default=True, help="Pixels, ROWSxCOLS.")
@click.option("--size", default=None, callback=_length,
              help="Width of the area (height from the shape: square pixels). "
                   "Default: grating/lines 5um, dna 1um, particles 2um.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random geometry and noise.")
@click.option("--artefacts", is_flag=True,
              help="Add AFM artefacts: 10 nm parabolic tip (grey dilation), 1/0.5 mrad tilt, scan-line noise.")
@click.option("--out", required=True, type=click.Path(dir_okay=False),
              help="FILE.png (16-bit heights, Gwyddion keys), .npy (metres, no size), .gwy or .gsf.")
@click.option("--preview", type=click.Path(dir_okay=False), default=None,
              help="Also render a figure (colour map, colour bar, scale bar) to this PNG.")
@click.option("--force", is_flag=True, help="Overwrite --out/--preview if they exist.")
@click.option("--json", "as_json", is_flag=True, help="Print what was written as JSON.")
def sample_cmd(kind, shape, size, seed, artefacts, out, preview, force, as_json):
    """Generate a synthetic specimen and write it (atomically) to --out."""
    from .io.specimen import SAVE_EXTENSIONS, save_specimen
    from .sim.specimens import make_specimen

    if os.path.splitext(out)[1].lower() not in SAVE_EXTENSIONS:
        raise ValueError(f"--out {out}: use a file name ending in " + ", ".join(SAVE_EXTENSIONS))
    for path in (out, preview):
        if path and os.path.exists(path) and not force:
            raise ValueError(f"{path} exists; use --force to overwrite it")
    if preview and os.path.abspath(preview) == os.path.abspath(out):
        raise ValueError("--preview must be a different file from --out")
    spec = make_specimen(kind, shape, size, seed, artefacts)
    save_specimen(spec, out, overwrite=force)
    res = {"kind": kind, "out": out, "shape": list(spec.shape), "x_size_m": spec.x_size_m,
           "y_size_m": spec.y_size_m, "pixel_size_m": list(spec.pixel_size_m), "z_min_m": float(spec.z_m.min()),
           "z_max_m": float(spec.z_m.max()), "seed": seed, "artefacts": artefacts}
    if preview:
        from .io.writers import write_png

        try:
            write_png(preview, spec.z_m, spec.pixel_size_m, f"{kind} (seed {seed})", overwrite=force)
        except FileExistsError as exc:
            raise ValueError(f"{exc}; use --force") from None
        res["preview"] = preview
    if as_json:
        _print_json(res)
        return
    click.echo(f"{kind}: {spec.summary()}")
    click.echo(f"  wrote {out}" + (f" (.npy keeps no physical size: {spec.x_size_m * 1e6:g} x "
                                   f"{spec.y_size_m * 1e6:g} um)" if out.lower().endswith(".npy") else ""))
    if preview:
        click.echo(f"  wrote {preview}")


def _num_list(text, kind, name):
    try:
        vals = [kind(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{name} must be a comma-separated list of numbers, got {text!r}") from None
    if not vals:
        raise ValueError(f"{name} is empty")
    return vals


def _inverse_design(model, q, zeta, freq_scale):
    if q != "inverse-optimal":
        return None
    from .control.inverse_optimal import PoleTargets, inverse_optimal_design, require_feasible

    return require_feasible(inverse_optimal_design(model, PoleTargets(zeta=zeta, freq_scale=freq_scale)))


def _input_state_weight(text):
    if text == "R":
        return "R"
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"--input-state-weight must be 'R' or a number, got {text!r}") from None


_q_option = click.option("--q", "q", type=click.Choice(["output", "inverse-optimal"]), default="output",
                         show_default=True,
                         help="State weight: afmscan's C'C per axis, or the paper's inverse-optimal Q (eq. 8).")
_zeta_option = click.option("--zeta", type=float, default=0.7, show_default=True,
                            help="Inverse-optimal design: damping of the target closed-loop poles.")
_fscale_option = click.option("--freq-scale", type=float, default=1.5, show_default=True,
                              help="Inverse-optimal design: frequency factor of the dominant modes (< 400 Hz).")
_isw_option = click.option("--input-state-weight", default="0", show_default=True,
                           help="Inverse-optimal: weight of the input state in eq. (8): 0 (the paper's "
                                "literal eq. 8), a number, or 'R' (the inverse problem's R = 1).")


@main.command("tune")
@click.option("--horizons", default="12,18,24", show_default=True, help="Horizons N (comma-separated).")
@click.option("--weights", default=None,
              help="gamma values of R = gamma I (default 0.03..10 for --q output, 1..10000 for inverse-optimal).")
@_q_option
@_zeta_option
@_fscale_option
@_isw_option
@click.option("--amplitude", default="5um", callback=_length, show_default=True, help="Step on both axes.")
@click.option("--duration", default="30ms", callback=_time, show_default=True, help="Simulated time per case.")
@click.option("--j-max", "j_max", type=int, default=20, show_default=True,
              help="FGM iterations of the implementable controller run beside the exact QP.")
@click.option("--reference", type=click.Choice(["daqp", "fgm"]), default="daqp", show_default=True,
              help="Exact closed loop: DAQP every sample, or the numba loop with FGM J = 1000.")
@click.option("--precondition", "precond", type=click.Choice(["sdp", "jacobi", "ruiz", "axis", "none"]),
              default="sdp", show_default=True, help="Diagonal preconditioner whose kappa is reported.")
@click.option("--seed", type=int, default=0, show_default=True)
@model_option
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Directory for tune-<q>.json, .md and .csv (Table I).")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Figure of settling time and kappa against gamma.")
@click.option("--scheduler", default=None,
              help="dask scheduler address; 'synchronous' runs in-process. Default: a local cluster.")
@click.option("--workers", type=int, default=2, show_default=True, help="Workers of the local cluster.")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False), default=None,
              help="Result cache directory (default ~/.cache/afmscan).")
@click.option("--no-cache", is_flag=True, help="Recompute every case (results are still written).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--json", "as_json", is_flag=True, help="Print Table I as JSON.")
def tune_cmd(horizons, weights, q, zeta, freq_scale, input_state_weight, amplitude, duration, j_max, reference,
             precond, seed, model_path, out, plot, scheduler, workers, cache_dir, no_cache, quiet, as_json):
    """Table I: settling time and kappa(H) over horizons N and weights R = gamma I (Section V)."""
    import os

    from .bench.sweeps import SweepRunner
    from .control.tuning import DEFAULT_GAMMAS, plot_tune_table, table_csv, table_markdown, tune_table
    from .stage.truth import truth_plant

    hs = _num_list(horizons, int, "--horizons")
    gs = _num_list(weights, float, "--weights") if weights else list(DEFAULT_GAMMAS[q])
    if j_max < 1:
        raise ValueError("--j-max must be at least 1")
    isw = _input_state_weight(input_state_weight)
    model = _load_stage(model_path)
    truth = truth_plant(model)
    inv = _inverse_design(model, q, zeta, freq_scale)
    runner = SweepRunner(cache_dir, scheduler, n_workers=workers, progress=not quiet, use_cache=not no_cache)
    res = tune_table(model, truth, hs, gs, q, inv, runner, input_state_weight=isw, amplitude_m=amplitude,
                     duration_s=duration, seed=seed, J_max=j_max, reference=reference, precondition=precond)
    res["cache"] = runner.last_stats
    if inv is not None:
        res["inverse_optimal"] = {k: v.summary(model.Ts_s) for k, v in inv.items()}
        res["inverse_optimal"]["targets"] = {"zeta": zeta, "freq_scale": freq_scale,
                                             "input_state_weight": isw}
    md = table_markdown(res["rows"], model.axis_names)
    files = {}
    if out:
        os.makedirs(out, exist_ok=True)
        base = os.path.join(out, f"tune-{q}")
        for ext, text in ((".md", md), (".csv", table_csv(res["rows"], model.axis_names)),
                          (".json", json.dumps(res, indent=2, default=_json_default, allow_nan=False))):
            tmp = base + ".part" + ext
            with open(tmp, "w") as fh:
                fh.write(text)
            os.replace(tmp, base + ext)
            files[ext[1:]] = base + ext
    if plot:
        plot_tune_table(plot, res["rows"], f"Table I ({q} weighting, {amplitude * 1e6:g} um step)")
        files["plot"] = plot
    res["files"] = files
    if as_json:
        _print_json(res)
        return
    click.echo(md, nl=False)
    s = res["summary"]
    click.echo(f"kappa grows with N: {s['kappa_increases_with_N']}; falls with gamma: "
               f"{s['kappa_decreases_with_gamma']}")
    for n, b in s["fastest"].items():
        click.echo(f"N = {n}: fastest settling {b['fastest_settle_s'] * 1e3:.2f} ms (slower axis) for gamma in "
                   f"[{b['gamma_range'][0]:g}, {b['gamma_range'][1]:g}]")
    c = res["cache"]
    click.echo(f"{c['computed']} case(s) computed, {c['cached']} from the cache ({c['cache_dir']})")
    for k, v in files.items():
        click.echo(f"  wrote {v}")


@main.command("fgm-study")
@click.option("--word-sizes", default="16,20,24,28,32", show_default=True, help="Fixed-point word sizes (bits).")
@click.option("--iterations", type=int, default=100, show_default=True, help="Largest FGM iteration count J.")
@click.option("--horizon", type=int, default=12, show_default=True, help="Horizon N.")
@click.option("--weights", default=None,
              help="gamma values, one panel each (default 0.06,1 for --q output; 100,1000,5000 for inverse-optimal).")
@_q_option
@_zeta_option
@_fscale_option
@_isw_option
@click.option("--amplitude", default="5um", callback=_length, show_default=True,
              help="Step of the closed-loop trajectory the QPs are taken from.")
@click.option("--states", "n_states", type=int, default=25, show_default=True,
              help="QPs sampled from the trajectory.")
@click.option("--window", default="10ms", callback=_time, show_default=True,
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
@click.option("--io-time", default="0us", callback=_time, show_default=True,
              help="Converter/I/O time that the 40 us sample must also hold.")
@click.option("--seed", type=int, default=0, show_default=True)
@model_option
@click.option("--plot", type=click.Path(dir_okay=False), default=None, help="Fig. 4 style figure.")
@click.option("--json", "as_json", is_flag=True, help="Print the study as JSON.")
def fgm_study_cmd(word_sizes, iterations, horizon, weights, q, zeta, freq_scale, input_state_weight, amplitude,
                  n_states, window, start, scaling, precond, j_check, tol, clock, dsp_slices, pass_overhead,
                  io_time, seed, model_path, plot, as_json):
    """Fig. 4: FGM error against iterations, float and fixed point, Richter bound, FPGA budget."""
    from .control import MPCConfig, design_controller
    from .control.fgm_study import conditioning_report, fgm_accuracy, plot_fgm_study, trajectory_qps
    from .control.hardware_budget import HardwareConfig, budget_for_controller
    from .control.tuning import axis_state_weights, design_controller_with_weights
    from .stage.truth import truth_plant
    from .units import parse_frequency
    from dataclasses import replace

    Ws = _num_list(word_sizes, int, "--word-sizes")
    if any(not 2 <= w <= 32 for w in Ws):
        raise ValueError("word sizes must be between 2 and 32 bits")
    if iterations < 1 or not 1 <= j_check <= iterations:
        raise ValueError("need --iterations >= --j-check >= 1")
    if n_states < 1 or horizon < 1:
        raise ValueError("--states and --horizon must be positive")
    gs = _num_list(weights, float, "--weights") if weights else ([0.06, 1.0] if q == "output" else [100.0, 1000.0, 5000.0])
    hw = HardwareConfig(clock_Hz=parse_frequency(clock), dsp_slices=dsp_slices, pass_overhead_cycles=pass_overhead,
                        io_time_s=io_time)
    model = _load_stage(model_path)
    hw = replace(hw, sample_period_s=model.Ts_s)
    truth = truth_plant(model)
    inv = _inverse_design(model, q, zeta, freq_scale)
    isw = _input_state_weight(input_state_weight)
    panels, out = [], {"q": q, "horizon": horizon, "word_sizes": Ws, "panels": []}
    for g in gs:
        cfg = MPCConfig(horizon=horizon, weighting="output", gamma=g, J_max=j_check)
        if q == "output":
            ctrl = design_controller(model, cfg)
        else:
            Qs, Rs = axis_state_weights(model, q, g, inv, isw)
            ctrl = design_controller_with_weights(model, Qs, Rs, cfg)
        qps = trajectory_qps(ctrl, truth, amplitude, max(0.03, window), seed, n_states, window)
        r = fgm_accuracy(qps, Ws, iterations, start, scaling, ctrl, j_check, tol, precond=precond)
        r.update(N=horizon, gamma=g, conditioning=conditioning_report(ctrl, j_check, tol))
        out["panels"].append(r)
        panels.append((f"N = {horizon}, γ = {g:g} ({q})", r))
    out["hardware"] = {str(w): budget_for_controller(ctrl, w, j_check, hw) for w in sorted(set(Ws) | {18, 32})}
    out["bits_needed"] = {f"{p['gamma']:g}": p["bits_needed"] for p in out["panels"]}
    if plot:
        plot_fgm_study(plot, panels)
        out["plot"] = plot
    if as_json:
        _print_json(out)
        return
    Jc = j_check
    for p in out["panels"]:
        a = p["at_J_check"]
        click.echo(f"N = {p['N']}, gamma = {p['gamma']:g}: kappa {p['kappa']:.0f}, {p['n_qps']} QPs, {start} start; "
                   f"max ||dU - dU*|| at J = {Jc}: float {a['float']:.2e} V, Richter bound {a['richter_bound']:.2e} V")
        click.echo("  fixed point: " + ", ".join(f"{w} bits {e:.2e}" + ("" if a["ok"][w] else " (fails)")
                                               for w, e in a["fixed"].items()))
        click.echo(f"  bits needed at J = {Jc}: " + (str(p["bits_needed"]) if p["bits_needed"] else
                                                    f"more than {max(Ws)}"))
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


@bench.command("faults")
@model_option
@click.option("--weighting", type=click.Choice(["inverse-optimal", "output"]), default="inverse-optimal",
              show_default=True)
@click.option("--gamma", type=float, default=None, help="R = gamma I (default per weighting).")
@click.option("--no-margins", is_flag=True, help="Skip the mismatch-margin search.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--json", "as_json", is_flag=True)
def bench_faults_cmd(model_path, weighting, gamma, no_margins, seed, as_json):
    """Faults in the simulated hardware, and the model mismatch the MPC tolerates."""
    from .control import design_controller
    from .sim.faults import fault_study

    ctrl = design_controller(_load_stage(model_path), _mpc_config(12, gamma, 20, weighting))
    r = fault_study(ctrl, seed=seed, margins=not no_margins)
    r["weighting"], r["gamma"] = weighting, ctrl.config.gamma
    if as_json:
        _print_json(r)
        return
    ms = lambda t: "never" if t is None else f"{t * 1e3:.2f}"  # noqa: E731
    click.echo(f"{weighting} weighting, R = {ctrl.config.gamma:g} I; 5 um step, then a 64 px μ-path scan")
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


if __name__ == "__main__":  # pragma: no cover
    main()
