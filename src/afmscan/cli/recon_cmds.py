"""``afmscan reconstruct``: rebuild a full image from a user's sub-sampled heights."""

from __future__ import annotations

import click

from ._app import main, print_json
from .options import input_path, length, output_path, shape
from .._shared.errors import InputError
from ..imaging.reconstruct_job import reconstruct_file
from ..recon import describe_methods


@main.command("reconstruct")
@click.argument("samples", type=input_path(dir_okay=False), required=False)
@click.option("--shape", "grid", default=None, callback=shape,
              help="Output pixels ROWSxCOLS (e.g. 512x512); default the mask's for NPZ, the run's for a run folder's samples.csv; required for other CSV.")
@click.option("--method", default=None, help="Reconstruction method (default auto: chosen per image from held-out samples); see --list-methods.")
@click.option("--out", "out", required=False, type=output_path(dir_okay=False),
              help="Output image: .npy (metres), .png, .gwy, .gsf or .tif (float32 metres).")
@click.option("--pixel-size", default=None, callback=length,
              help="Pixel size (e.g. 10nm): PNG scale bar; required for .gwy/.gsf/.tif.")
@click.option("--lam", type=float, default=None,
              help="Regularisation weight as a fraction of the height range (default: noise / range).")
@click.option("--noise", default=None, callback=length, help="Known height noise (e.g. 0.2nm).")
@click.option("--channel", default=None,
              help="CSV column (default height) or NPZ array (default values) holding the heights.")
@click.option("--force", is_flag=True, help="Overwrite --out if it exists.")
@click.option("--no-calibration", is_flag=True,
              help="gmrf: skip the calibration of its uncertainty on held-out μ-paths (a second fit).")
@click.option("--path-offsets", is_flag=True,
              help="Estimate and remove a height offset and slope per path (μ-path runs along rows) first.")
@click.option("--uncertainty", is_flag=True,
              help="Methods other than gmrf: also a σ map (gmrf's posterior std as the shape, calibrated on the "
                   "method's own held-out paths; costs a GMRF fit and a second run of the method).")
@click.option("--list-methods", is_flag=True, help="List the methods and exit.")
@click.option("--json", "as_json", is_flag=True, help="Print the facts as JSON.")
def reconstruct_cmd(samples, grid, method, out, pixel_size, lam, noise, channel, force, no_calibration, path_offsets,
                    uncertainty, list_methods, as_json):
    """Rebuild a full image from sub-sampled heights.

    SAMPLES is a CSV with columns row, col (pixel units, fractional allowed) and height
    (metres); other columns are ignored. Or an .npz with 'mask' (bool HxW) and 'values'
    (HxW, or 1-D in row-major mask order).
    """
    if list_methods:
        for name, desc in describe_methods().items():
            click.echo(f"{name:<11} {desc}")
        return
    if not samples:
        raise InputError("give the SAMPLES file (CSV row,col,height or NPZ mask,values)")
    facts = reconstruct_file(samples, out, grid, method, pixel_size, lam, noise, force, channel=channel,
                             calibrate=not no_calibration, path_offsets=path_offsets, uncertainty=uncertainty)
    if as_json:
        print_json(facts)
        return
    ch = facts.get("choice")
    p = facts.get("path_offsets")
    po = f", path offsets {p['offset_rms_m'] * 1e9:.3g} nm rms over {p['n_corrected']} paths" if p else ""
    chose = f" (chose {ch['method']}, held-out RMS {ch['holdout_rms_m'] * 1e9:.3g} nm)" if ch else ""
    click.echo(f"reconstructed {facts['shape'][0]}x{facts['shape'][1]} from {facts['n_samples']} samples "
               f"({facts['fraction']:.1%} of the pixels) with {facts['method']}{chose}{po} in {facts['time_s']:.2f} s; "
               f"wrote {out}")
    un = facts["uncertainty"]
    if not un["available"]:
        click.echo(f"  {un['why']}")
        return
    where = "as its channel 'Uncertainty (1 sigma)'" if un["file"] == out else f"to {un['file']}"
    click.echo(f"  σ (mean {un['mean_std_m'] * 1e9:.3g} nm: {un['sigma']}) written {where}")
    cal = un["calibration"]
    if cal.get("available", True):
        click.echo(f"  calibration on {cal['over']} held out ({cal['n_held']} samples): {cal['within_1sigma']:.3f} "
                   f"within ±1σ, {cal['within_2sigma']:.3f} within ±2σ (target {cal['target_1sigma'][0]:.2f}-"
                   f"{cal['target_1sigma'][1]:.2f}, {cal['target_2sigma'][0]:.2f}-{cal['target_2sigma'][1]:.2f})")
    else:
        click.echo(f"  calibration not available: {cal['why']}")
