"""``afmscan sample``: write a synthetic specimen (grating, CS-20NG as measured, lines, DNA, particles)."""

from __future__ import annotations

import click

from ._app import main, print_json
from .options import length, output_path, shape
from ..sim.specimens import write_sample


@main.command("sample")
@click.option("--kind", type=click.Choice(["grating", "cs20ng", "lines", "dna", "particles"]), default="grating",
              show_default=True, help="CS-20NG-like hole grating (500 nm pitch, 20 nm deep), the CS-20NG as the "
                                      "NPXY100A measured it (round holes, rotated, sheared lattice), line grating "
                                      "(1 um pitch, 20 nm), DNA-like strands (2 nm high), spherical-cap particles.")
@click.option("--shape", "grid", default="512x512", callback=shape, show_default=True, help="Pixels, ROWSxCOLS.")
@click.option("--size", default=None, callback=length,
              help="Width of the area (height from the shape: square pixels). "
                   "Default: grating/cs20ng/lines 5um, dna 1um, particles 2um.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the random geometry and noise.")
@click.option("--artefacts", is_flag=True,
              help="Add AFM artefacts: 10 nm parabolic tip (grey dilation), 1/0.5 mrad tilt, scan-line noise.")
@click.option("--out", required=True, type=output_path(dir_okay=False),
              help="FILE.png (16-bit heights, Gwyddion keys), .npy (metres, no size), .gwy or .gsf.")
@click.option("--preview", type=output_path(dir_okay=False), default=None,
              help="Also render a figure (colour map, colour bar, scale bar) to this PNG.")
@click.option("--force", is_flag=True, help="Overwrite --out/--preview if they exist.")
@click.option("--json", "as_json", is_flag=True, help="Print what was written as JSON.")
def sample_cmd(kind, grid, size, seed, artefacts, out, preview, force, as_json):
    """Generate a synthetic specimen and write it (atomically) to --out."""
    spec, res = write_sample(kind, out, grid, size, seed, artefacts, preview, force)
    if as_json:
        print_json(res)
        return
    click.echo(f"{kind}: {spec.summary()}")
    click.echo(f"  wrote {out}" + (f" (.npy keeps no physical size: {spec.x_size_m * 1e6:g} x "
                                   f"{spec.y_size_m * 1e6:g} um)" if out.lower().endswith(".npy") else ""))
    if preview:
        click.echo(f"  wrote {preview}")
