"""``afmscan step``: setpoint steps under the MPC or the saturated linear law (paper Figs. 5-7)."""

from __future__ import annotations

import click

from ._app import main, print_json
from .options import (force_option, json_option, length, load_stage, model_option, mpc_config, mpc_options, number_list,
                      output_path, time)
from .._shared.fileio import check_output
from ..control import design_controller
from ..sim.qp_accuracy import EXACT_SECONDS_PER_SAMPLE, fgm_vs_exact
from ..sim.qp_log import save_qp_log
from ..sim.sim_budget import check_samples, seconds_per_sample
from ..sim.step import step_report, step_response
from ..stage.truth import truth_plant
from ..studies.thresholds import step_sweep
from ..units import parse_length
from ..viz.step_figure import plot_step


def _ms(t):
    return "never" if t is None else f"{t * 1e3:.2f}"


@main.command("step")
@click.option("--amplitude", default="8um", callback=length, show_default=True,
              help="Step size (e.g. 5um, 7.465um).")
@click.option("--controller", type=click.Choice(["mpc", "linear"]), default="mpc", show_default=True,
              help="FGM-solved MPC or the saturated linear law of eq. (7).")
@click.option("--axis", "axis_sel", type=click.Choice(["x", "y", "both"]), default="both", show_default=True)
@click.option("--duration", default="30ms", callback=time, show_default=True, help="Simulated time.")
@mpc_options
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of noise and drift.")
@model_option
@click.option("--plot", type=output_path(dir_okay=False), default=None,
              help="Figure of output, u and du against time (paper Figs. 5-7), both controllers.")
@click.option("--save-qp", type=output_path(dir_okay=False), default=None,
              help="Write every sample's QP (H, Phi, du_max, J_max, xi_e, U0, U) to this .npz.")
@click.option("--sweep", default=None,
              help="Comma-separated step sizes (e.g. 0.5um,2um,5um,8um): run both controllers on each "
                   "and report the thresholds where constraints start to matter.")
@force_option
@json_option
def step_cmd(amplitude, controller, axis_sel, duration, tuning, horizon, weighting, gamma, j_max, seed, model_path,
             plot, save_qp, sweep, force, as_json):
    """Simulate a setpoint step on the truth plant under MPC or the saturated linear law."""
    for path, opt in ((plot, "--plot"), (save_qp, "--save-qp")):
        if path:
            check_output(path, overwrite=force, name=opt)

    model = load_stage(model_path)
    cfg = mpc_config(tuning, horizon, weighting, gamma, j_max)

    amplitudes = number_list(sweep, parse_length, "--sweep")
    n_sweep = len(amplitudes or ())
    # per sample: the FGM's run(s) (a sweep and a plot run the linear law too, at less cost), and for
    # a single MPC step its exact-QP twin (fgm_vs_exact)

    runs = 2 * n_sweep if amplitudes else (2 if plot else 1)
    exact = EXACT_SECONDS_PER_SAMPLE if (controller == "mpc" and not amplitudes) else 0.0
    check_samples(duration, model.Ts_s, "--duration", passes=runs,
                  sample_seconds=seconds_per_sample(cfg) + exact / runs)
    ctrl = design_controller(model, cfg)
    truth = truth_plant(model)
    axes = model.axis_names if axis_sel == "both" else (axis_sel,)
    if amplitudes:
        out = step_sweep(ctrl, truth, amplitudes, axes, duration, seed)
        if as_json:
            print_json(out)
            return
        click.echo("step [um]  MPC 1% settle [ms] per axis   linear 1% settle [ms]   linear stable")
        for row in out["rows"]:
            m_, l_ = row["mpc"]["settle_time_s"], row["linear"]["settle_time_s"]
            click.echo(f"{row['amplitude_m'] * 1e6:9.3f}  {' / '.join(_ms(m_[a]) for a in axes):26s}"
                       f"{' / '.join(_ms(l_[a]) for a in axes):24s}{row['linear']['stable']}")
        fails = out["linear_fails_from_m"]
        click.echo(f"constraints inactive (MPC = linear law) below {out['inactive_threshold_m'] * 1e6:.3f} um; "
                   f"saturated linear law fails from "
                   + ("-" if fails is None else f"{fails * 1e6:g} um") + " while the MPC settles")
        return
    res = step_response(ctrl, truth, amplitude, axes, duration, controller, seed, log_qp=controller == "mpc")
    report = step_report(res, ctrl, amplitude, axes, noise_m_rms=truth.config.sensor_noise_m_rms)
    if controller == "mpc":
        report["fgm_vs_exact"] = fgm_vs_exact(ctrl, truth, res, amplitude, axes, seed)
    if save_qp:
        save_qp_log(save_qp, ctrl, res, overwrite=force)
        report["qp_log"] = save_qp
    if plot:
        other = "linear" if controller == "mpc" else "mpc"
        res_other = step_response(ctrl, truth, amplitude, axes, duration, other, seed)
        label = {"mpc": "MPC (FGM, J=%d)" % ctrl.config.J_max, "linear": "saturated linear law"}
        plot_step(plot, {label[controller]: res, label[other]: res_other}, amplitude, axes, model.du_max_V,
                  overwrite=force)
        report["plot"] = plot
    if as_json:
        print_json(report)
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
    if "fgm_vs_exact" in report:
        fe = report["fgm_vs_exact"]
        q, qt = fe["qp"], fe["qp_transient"]
        click.echo(f"  FGM (J = {ctrl.config.J_max}) vs exact QP: solution error p50 / p99 / max "
                   f"{q['error']['p50']:.1e} / {q['error']['p99']:.1e} / {q['error']['max']:.1e} over {q['n_qp']} QPs "
                   f"({qt['error']['max']:.1e} max over the {fe['transient_s'] * 1e3:.2f} ms transient); "
                   f"output within {fe['max_output_deviation_rel']:.1e} of the step of the exact loop's")
    if report["relative_band_below_noise"]:
        click.echo("  note: the 1 % band is narrower than 3x the sensor noise; read the 20 nm figure")
