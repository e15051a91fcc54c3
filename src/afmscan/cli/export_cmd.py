"""``afmscan export``: the tuned controller as C99 for an embedded target (float or fixed point)."""

from __future__ import annotations

import click

from ._app import main, print_json
from .options import force_option, json_option, load_stage, model_option, mpc_config, mpc_options, output_path
from ..control import design_controller
from ..export import export_controller
from ..export.job import check_target


@main.command("export")
@click.option("--target", default="c", show_default=True, help="What to generate (c: C99 sources).")
@click.option("--out", "out", default=None, type=output_path(),
              help="Folder to create for the export (default afmscan-out/export-c/, or export-c-qM.N/).")
@model_option
@mpc_options
@click.option("--fixed", "fixed", default=None, metavar="Qm.n",
              help="The FGM in fixed point: iterates in Qm.n (m integer bits, n fraction bits, a sign bit: "
                   "W = m + n + 1 <= 32 bit words; Q3.28 is afmscan's 32-bit design). Default: double.")
@click.option("--verify", is_flag=True,
              help="Compile the export with cc, check it against afmscan's closed loop and time it "
                   "against the numba kernels; the figures go into its README.md.")
@force_option
@json_option
def export_cmd(target, out, model_path, fixed, verify, force, as_json, **tuning):
    """Export the MPC (estimator, error state, warm start, FGM) as C99 with its tables."""
    check_target(target)
    model = load_stage(model_path)
    ctrl = design_controller(model, mpc_config(**tuning))
    res = export_controller(ctrl, out, target=target, fixed=fixed, overwrite=force, verify=verify,
                            progress=None if as_json else (lambda msg: click.echo(f"  {msg}", err=True)))
    if as_json:
        print_json(res.summary())
        return
    ops, mem, b = res.operations, res.memory, res.fpga
    click.echo(f"wrote {res.out}/: {', '.join(res.files)} ({res.arithmetic})")
    click.echo(f"  per sample: {ops['total']} multiply-adds ({ops['estimator']} estimator, {ops['fgm']} FGM, "
               f"J = {ops['J_max']}); tables {mem['tables']} B, state {mem['state']} B")
    click.echo(f"  FPGA (Fig. 3, {b['word_bits']} bit): {b['macs']} MACs, {b['dsp_slices']} DSP slices, "
               f"{b['time_sample_s'] * 1e6:.2f} us per sample of {b['sample_period_s'] * 1e6:g} us")
    v = res.verification
    if v:
        if "fgm_max_abs_error_over_du_max" in v:
            click.echo(f"  verified on {v['n_qps']} QPs: max |dU|/du_max {v['fgm_max_abs_error_over_du_max']:.2g} "
                       f"(FGM), {v['step']['u_max_abs_error_over_du_max']:.2g} (step, u)")
        else:
            click.echo(f"  verified on {v['n_qps']} QPs: {v['fgm_int_mismatches']} integers differ from afmscan's "
                       f"fixed-point kernel; fixed vs float max |dU|/du_max "
                       f"{v['fixed_vs_float_fgm_max_abs_error_over_du_max']:.2g}")
        tm = v.get("timing")
        if tm:
            click.echo(f"  C step {tm['c_step_us']:.2f} us per sample, numba closed loop "
                       f"{tm['numba_closed_loop_sample_us']:.2f} us (ratio {tm['step_ratio_c_over_numba_loop']:.2f}; "
                       f"CPU time, shared machine)")
