"""``afmscan calibrate``: an instrument's z drift and z noise from two consecutive rasters."""

from __future__ import annotations

import click

from ._app import main, print_json
from .options import force_option, frequency, input_path, json_option, length, output_path
from .._shared.errors import InputError
from .._shared.fileio import check_output, write_text
from .._shared.validate import check_positive
from ..io.read import read_specimen
from ..recon.drift_fit import fit_drift_and_noise
from ..sim.instrument import calibrated_profile, instrument_toml, load_instrument
from dataclasses import asdict
import datetime
import os


def _base(ctx, param, value):
    """Read ``--base`` (a shipped profile's name or a TOML file) before any other work."""
    try:
        return load_instrument(value)
    except InputError as exc:        # its messages name --instrument, the option of the other commands
        raise InputError(str(exc).replace("--instrument", "--base")) from None


def _read_pair(raster_a, raster_b, size, channel):
    """Both rasters, refused unless they are the same grid over the same area."""
    a, b = (read_specimen(p, size_m=size, channel=channel) for p in (raster_a, raster_b))
    if a.z_m.shape != b.z_m.shape:
        raise InputError(f"{raster_b} is {b.z_m.shape[0]} x {b.z_m.shape[1]} px and {raster_a} "
                         f"{a.z_m.shape[0]} x {a.z_m.shape[1]} px: the two rasters must be the same grid")
    if abs(a.x_size_m - b.x_size_m) > 1e-6 * a.x_size_m:
        raise InputError(f"{raster_b} is {b.x_size_m * 1e6:.4g} um wide and {raster_a} {a.x_size_m * 1e6:.4g} um: "
                         f"the two rasters must be of the same area")
    return a, b


@main.command("calibrate", short_help="Fit an instrument's z drift and noise from two consecutive rasters.")
@click.argument("raster_a", type=input_path(dir_okay=False))
@click.argument("raster_b", type=input_path(dir_okay=False))
@click.option("--line-rate", required=True, callback=frequency, help="Line rate both rasters were taken at (e.g. 1Hz).")
@click.option("--channel", default=None, help="Channel of both files (default: the height channel; 'afmscan info').")
@click.option("--size", default=None, callback=length, help="Image width for files without a physical size "
                                                            "(PNG/TIFF/NPY; default 5um).")
@click.option("--base", default=None, metavar="NAME|FILE.toml", callback=_base,
              help="Profile the other parameters come from (default npxy100a-2019).")
@click.option("--out", default=None, type=output_path(dir_okay=False),
              help="Write the calibrated profile here (TOML; 'afmscan image --instrument FILE').")
@force_option
@json_option
def calibrate_cmd(raster_a, raster_b, line_rate, channel, size, base, out, force, as_json):
    """Fit z drift (rate, random walk) and z noise (rms, lag-1 autocorrelation) from RASTER_A and
    RASTER_B, two trace rasters of the same area taken one after the other at --line-rate, as
    measured (not levelled); with --out, write --base with those values as a profile."""
    check_positive(line_rate, "--line-rate", "Hz")
    if out:
        check_output(out, overwrite=force, name="--out")
    a, b = _read_pair(raster_a, raster_b, size, channel)
    rows, cols = a.z_m.shape
    fit = fit_drift_and_noise(a.z_m, b.z_m, 1.0 / line_rate, a.x_size_m / cols)
    source = f"afmscan calibrate {raster_a} {raster_b} ({datetime.date.today().isoformat()})"
    prof = calibrated_profile(base, fit, 1.0 / line_rate, cols, source)
    if out:
        write_text(out, instrument_toml(prof), overwrite=force)
    res = {"raster_a": raster_a, "raster_b": raster_b, "shape": [rows, cols], "line_rate_Hz": line_rate,
           "pixel_size_m": a.x_size_m / cols, "fit": {**asdict(fit), "residual_db": fit.residual_db},
           "base": base.name, "profile": prof.summary(), "out": os.path.abspath(out) if out else None}
    if as_json:
        print_json(res)
        return
    _echo(res, fit, prof)


def _echo(res, fit, prof):
    z, t = prof.z, prof.timing
    click.echo(f"{res['raster_a']} then {res['raster_b']}: {res['shape'][0]} x {res['shape'][1]} px, "
               f"{res['pixel_size_m'] * 1e9:.3g} nm pixels at {res['line_rate_Hz']:g} Hz (frames "
               f"{fit.frame_interval_s:.4g} s apart)")
    click.echo(f"  z drift {fit.drift_rate_m_per_s * 1e9:.3g} ± {fit.drift_rate_sd_m_per_s * 1e9:.2g} nm/s, "
               f"random walk {fit.random_walk_m_per_sqrt_s * 1e9:.3g} nm/√s")
    tau = (f"correlation time {z.z_noise_correlation_s * 1e3:.3g} ms" if z.coloured_noise else "white")
    click.echo(f"  z noise {fit.noise_rms_m * 1e9:.3g} nm rms, lag-1 autocorrelation {fit.noise_lag1:.3f} ({tau})")
    click.echo(f"  lateral shift of B against A: {fit.shift_px[0]}, {fit.shift_px[1]} px "
               f"({fit.xy_shift_m[0] * 1e9:.3g}, {fit.xy_shift_m[1] * 1e9:.3g} nm; not in the profile)")
    click.echo(f"  repeatability PSNR: measured {fit.repeatability_psnr_db:.2f} dB, the fitted model's "
               f"{fit.model_psnr_db:.2f} dB (residual {fit.residual_db:+.2f} dB)")
    if res["out"]:
        click.echo(f"  wrote {res['out']}: {res['base']} with these z drift and noise values "
                   f"(white noise {t.height_noise_m_rms * 1e9:.3g} nm)")
    else:
        click.echo(f"  (--out PROFILE.toml writes {res['base']} with these values)")
