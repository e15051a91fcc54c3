"""``afmscan model`` and ``afmscan identify``: the stage model and system identification."""

from __future__ import annotations

import click

from ._app import main, print_json
from .options import force_option, frequency, input_path, json_option, load_stage, model_option, output_path, time
from .._shared.errors import InputError
from .._shared.fileio import check_output
from ..stage import save_model
from ..stage.frf_io import fit_to_measured, load_frf, save_frf as write_frf
from ..stage.identify_job import identify_job, singular_value_ratios
from ..stage.truth import truth_plant
from ..viz.stage_figure import plot_stage_frf


@main.command("model")
@model_option
@json_option
@click.option("--plot", type=output_path(dir_okay=False), default=None,
              help="Write the frequency-response figure (paper Fig. 1 style) to this file.")
@click.option("--save", type=output_path(dir_okay=False), default=None,
              help="Write the model (A, B, C, D, Ts, ... as plain arrays) to this .npz file.")
@click.option("--measured", type=input_path(exists=True, dir_okay=False), default=None,
              help="Measured x-axis FRF (JSON or CSV): report the model's error against it and overlay it on --plot.")
@force_option
def model_cmd(model_path, as_json, plot, save, measured, force):
    """Describe the stage model: states, delay, DC gains, resonances, limits."""
    for path, opt in ((save, "--save"), (plot, "--plot")):
        if path:
            check_output(path, overwrite=force, name=opt)
    model = load_stage(model_path)
    facts = model.facts()
    meas = {}
    if measured:
        meas["x"] = load_frf(measured)
        facts["x_fit_to_measured_frf"] = fit_to_measured(model.axis("x"), meas["x"])
    if save:
        save_model(model, save, overwrite=force)
        facts["saved_to"] = save
    if plot:
        plot_stage_frf(plot, model, truth_plant(model), meas, overwrite=force)
        facts["plot"] = plot
    if as_json:
        print_json(facts)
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
@click.argument("frf_file", required=False, type=input_path(dir_okay=False))
@click.option("--simulate", is_flag=True,
              help="Measure the FRF first by swept sines on the truth plant of the stage model.")
@click.option("--axis", default="x", show_default=True,
              help="Name of the identified axis; with --simulate, the axis that is swept.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the truth plant's drift and noise.")
@model_option
@click.option("--order", default=None,
              help="Order of the delay-free part, or 'auto' (from the Hankel singular values). "
                   "Default 12; with --simulate the stage model's order of that axis.")
@click.option("--delay", type=int, default=None,
              help="Known input delay in samples (default 10, the paper's n_d; with --simulate the "
                   "stage model's). The delay-free part is strictly proper (D = 0).")
@click.option("--channel", default="G_uz2stage", show_default=True, help="Channel of a JSON FRF file.")
@click.option("--ts", default=None, callback=time,
              help="Sample period if the FRF file has none (CSV), e.g. 40us. Default 40us.")
@click.option("--f-min", default="10Hz", callback=frequency, show_default=True,
              help="Lower end of the fit and error band.")
@click.option("--f-max", default="5kHz", callback=frequency, show_default=True,
              help="Upper end of the fit and error band.")
@click.option("--no-refine", is_flag=True, help="Plain ERA: skip the least-squares refinement.")
@click.option("--plot", type=output_path(dir_okay=False), default=None,
              help="Write the fit figure (measured vs model, poles and zeros, error) to this file.")
@click.option("--out", type=output_path(dir_okay=False), default=None,
              help="Write the identified model (.npz, readable by --model of every command).")
@click.option("--merge", type=input_path(dir_okay=False), default=None,
              help="Model .npz to which the identified axis is added (or in which it replaces the "
                   "axis of the same name); the result goes to --out.")
@click.option("--save-frf", type=output_path(dir_okay=False), default=None,
              help="Write the FRF used (e.g. the simulated sweep) to this .json or .csv file.")
@force_option
@json_option
def identify_cmd(frf_file, simulate, axis, seed, model_path, order, delay, channel, ts, f_min, f_max,
                 no_refine, plot, out, merge, save_frf, force, as_json):
    """Identify a stage axis from its FRF: delay removal, ERA, refinement (paper Section II).

    FRF_FILE is a measured FRF (the JSON layout of the shared data or a freq_Hz,re,im CSV);
    or give --simulate to measure one by swept sines on the simulated truth plant first.
    """
    if merge and not out:
        raise InputError("--merge needs --out (the file to write the merged model to)")
    for path, opt in ((out, "--out"), (plot, "--plot"), (save_frf, "--save-frf")):
        if path:
            check_output(path, overwrite=force, name=opt)
    job = identify_job(load_stage(model_path), frf_file, simulate=simulate, axis=axis, seed=seed, order=order,
                       delay_samples=delay, channel=channel, Ts_s=ts, band_Hz=(f_min, f_max),
                       refine=not no_refine, merge_path=merge)
    res = job.report
    if save_frf:
        write_frf(job.frf, save_frf, overwrite=force)
        res["frf_saved_to"] = save_frf
    if out:
        save_model(job.merged, out, overwrite=force)
        res["saved_to"] = out
        res["saved_axes"] = list(job.merged.axis_names)
    if plot:
        plot_stage_frf(plot, job.model, job.truth, {axis: job.frf}, error_band_Hz=(f_min, f_max),
                       model_label="identified model", overwrite=force)
        res["plot"] = plot
    if as_json:
        print_json(res)
        return
    source = res["source"]
    click.echo(f"identified {axis} axis: order {res['order']} + delay {res['delay_samples']} samples, "
               f"Ts = {res['Ts_s'] * 1e6:g} us, from "
               + (f"a simulated swept sine ({source['n_frequencies']} frequencies, "
                  f"{source['duration_s']:.1f} s, |du| <= {source['max_du_V']:.3f} V/sample)"
                  if simulate else frf_file))
    click.echo(f"  relative error over {f_min:g}-{f_max:g} Hz ({res['n_points']} points): "
               f"median {100 * res['median_rel_error']:.2f} %, max {100 * res['max_rel_error']:.1f} %"
               f"  (ERA alone: median {100 * res['era_median_rel_error']:.2f} %)")
    click.echo(f"  DC gain {res['dc_gain']:.4f} V/V, max |pole| {res['max_pole_magnitude']:.5f}")
    click.echo("  modes: " + ", ".join(
        f"{m['frequency_Hz']:.1f} Hz" + (" (real)" if m["damping"] >= 0.999999 else f" zeta {m['damping']:.3f}")
        for m in res["modes"]))
    click.echo("  Hankel singular values / s1: " + " ".join(f"{v:.3g}" for v in singular_value_ratios(res))
               + f"  (suggested order {res['suggested_order']})")
    for r in res.get("resonances", []):
        click.echo(f"  resonance {r['reference_Hz']:.1f} Hz (model) -> {r['identified_Hz']:.1f} Hz "
                   f"({100 * r['rel_error']:.2f} %)" if r["identified_Hz"] else
                   f"  resonance {r['reference_Hz']:.1f} Hz (model) -> not found")
    for key in ("frf_saved_to", "saved_to", "plot"):
        if key in res:
            click.echo(f"  wrote {res[key]}")
