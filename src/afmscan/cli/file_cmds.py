"""``afmscan info`` and ``afmscan convert``: what a height-map file holds, and one format to another."""

from __future__ import annotations

import click

from ._app import main, print_json
from ..io.level import LEVELLING
from .options import force_option, input_path, json_option, length, output_path
from ..io.info import convert_file, describe_file


def _um(v):
    return f"{v * 1e6:.4g}"


@main.command("info")
@click.argument("file", type=input_path(dir_okay=False))
@json_option
def info_cmd(file, as_json):
    """List the channels of FILE: name, pixels, physical size and units (* = the default height channel).

    FILE is any format afmscan reads: .png .tif .npy .gwy .gsf .mi .nid natively, every other
    format Gwyddion reads with the formats extra (pip install 'afmscan[formats]').
    """
    d = describe_file(file)
    if as_json:
        print_json(d)
        return
    click.echo(f"{file}: {d['format']} (read by {d['reader']}), {len(d['channels'])} channel(s)")
    for c in d["channels"]:
        mark = "*" if c["name"] == d["default_channel"] else " "
        shape = f"{c['shape'][0]} x {c['shape'][1]} px" if c.get("shape") else "? px"
        size = f"{_um(c['size_m'][0])} x {_um(c['size_m'][1])} um" if c.get("size_m") else "no size"
        if "default" in str(c.get("xy_unit")):
            size += " (--size)"
        gwy = f"  (Gwyddion: {c['gwyddion_name']})" if c.get("gwyddion_name") and c["gwyddion_name"] != c["name"] else ""
        click.echo(f" {mark} {c['name']:<32} {shape:<16} {size:<22} z unit {c['z_unit'] or '(none)'}{gwy}")
    if d["default_channel"] is None:
        click.echo(f"  no default height channel: {d.get('default_error', '')}")


@main.command("convert")
@click.argument("file", type=input_path(dir_okay=False))
@click.option("--out", required=True, type=output_path(dir_okay=False),
              help="OUT.npy (metres), .gwy, .gsf, .tif (float32 metres with the size) or .png (16-bit, "
                   "with Gwyddion's scale keys).")
@click.option("--channel", default=None, help="Channel to convert (default: the height channel; see 'afmscan info').")
@click.option("--size", default=None, callback=length, help="Width for files without a physical size (PNG/TIFF/NPY).")
@click.option("--z-range", default=None, callback=length, help="Height range of an 8/16-bit PNG/TIFF.")
@click.option("--level", type=click.Choice(list(LEVELLING)), default="none", show_default=True,
              help="Levelling before writing (default: heights as read).")
@force_option
@json_option
def convert_cmd(file, out, channel, size, z_range, level, force, as_json):
    """Write one channel of FILE to --out, heights as read (no levelling unless --level)."""
    r = convert_file(file, out, channel=channel, size_m=size, z_range_m=z_range, level=level, overwrite=force)
    if as_json:
        print_json(r)
        return
    click.echo(f"{file} [{r['channel']}]: {r['shape'][0]} x {r['shape'][1]} px over {_um(r['size_m'][0])} x "
               f"{_um(r['size_m'][1])} um, z range {r['z_range_m'] * 1e9:.4g} nm"
               + ("" if level == "none" else f", levelled ({level})") + f"; wrote {out}")
