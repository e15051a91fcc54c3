"""What a height-map file holds (``afmscan info``) and one file to another (``afmscan convert``)."""

from __future__ import annotations

from pathlib import Path

from .._shared.errors import InputError
from .._shared.fileio import check_output
from .gwy_container import read_gwy_container
from .level import LEVELLING, apply_levelling
from .read import check_regular_file, read_specimen, READERS
from .read_gwy import gwy_channel_info, gwy_channels
from .read_gwyddion import gwyddion_available, gwyddion_container
from .read_mi import mi_header
from .read_nid import nid_header
from .specimen import header_number, header_whole, is_length_unit, length_factor, save_specimen, Specimen
from .._shared.validate import check_choice

__all__ = ["describe_file", "convert_file", "CONVERT_EXTENSIONS", "LEVELLING"]

#: what ``convert`` writes
CONVERT_EXTENSIONS = (".npy", ".gwy", ".gsf", ".png", ".tif", ".tiff")
#: levelling ``convert`` may apply (none by default: heights as read)


def _size_m(size, unit, what):
    if size is None:
        return None
    try:
        f = length_factor(unit, what)
    except InputError:
        return None
    return [float(size[0]) * f, float(size[1]) * f]


def _check_file(p):
    check_regular_file(p, "height-map file")
    if p.stat().st_size == 0:
        raise InputError(f"{p.name}: file is empty")


def _native_channels(p, ext):
    """[{name, shape, size, xy_unit, z_unit, height}] from the headers of the native formats."""
    if ext == ".gwy":
        return gwy_channel_info(gwy_channels(read_gwy_container(p)))
    if ext == ".mi":
        glob, buffers, _, _ = mi_header(p)

        def num(k, parse=header_number):
            try:
                return parse(glob[k], p.name, k)
            except (KeyError, InputError):
                return None
        shape = [num("yPixels", header_whole), num("xPixels", header_whole)]
        shape = None if None in shape else shape
        size = [num("xLength"), num("yLength")]
        return [{"name": b["name"], "shape": shape, "size": None if None in size else size, "xy_unit": "m",
                 "z_unit": b["unit"], "height": is_length_unit(b["unit"])} for b in buffers]
    if ext == ".nid":
        _, blocks, _ = nid_header(p)
        out = []
        for b in blocks:
            try:
                size = [header_number(b[k], p.name, k) for k in ("Dim0Range", "Dim1Range")]
            except (KeyError, InputError):
                size = None
            out.append({"name": b["name"], "gwyddion_name": b["gwyddion_name"], "shape": [b["lines"], b["points"]],
                        "size": size,
                        "xy_unit": b.get("Dim0Unit", "m"), "z_unit": b.get("Dim2Unit", ""),
                        "height": is_length_unit(b.get("Dim2Unit", ""))})
        return out
    # one channel (.gsf, .npy) or the colour planes of an image: what the reader gives
    spec = read_specimen(p)
    unit = "m" if ext in (".gsf", ".npy") or spec.metadata.get("z_from", "").startswith(("Gwy", "afmscan")) \
        else "m (grey levels scaled, --z-range)"
    chans = [spec.channel]
    if str(spec.metadata.get("colour", "")).startswith("rgb ("):
        chans += ["red", "green", "blue"]
    return [{"name": c, "shape": list(spec.shape), "size": [spec.x_size_m, spec.y_size_m],
             "xy_unit": "m" if spec.metadata.get("size_from") == "file" or
             str(spec.metadata.get("size_from", "")).startswith("Gwy") else "m (default width, --size)",
             "z_unit": unit, "height": True} for c in chans]


def describe_file(path):
    """The channels of a height-map file, with their pixels, physical size and units.

    Parameters
    ----------
    path : str or os.PathLike
        Any format :func:`afmscan.io.read_specimen` reads.

    Returns
    -------
    dict
        ``file``, ``format``, ``reader`` (``"afmscan"`` or ``"Gwyddion (<module>)"``),
        ``channels`` (each ``name``, ``shape`` [rows, cols], ``size_m`` [width, height] in
        metres or None, ``xy_unit``, ``z_unit``, ``height``: whether it is in a length unit)
        and ``default_channel`` (what ``image``/``convert`` read without ``--channel``; None
        with ``default_error`` when the file has no readable height channel).
    """
    p = Path(path)
    _check_file(p)
    ext = p.suffix.lower()
    if ext in READERS:
        chans = _native_channels(p, ext)
        fmt, reader = ext.lstrip("."), "afmscan"
    else:
        if not gwyddion_available():
            read_specimen(p)            # raises the one-line "install the formats extra" message
        container, module = gwyddion_container(p)
        chans = gwy_channel_info(gwy_channels(container))
        fmt, reader = f"gwyddion:{module or 'unknown'}", f"Gwyddion ({module or 'unknown module'})"
    for c in chans:
        c["size_m"] = _size_m(c.pop("size", None), str(c.get("xy_unit", "m")).split(" ")[0], p.name)
    out = {"file": str(p), "format": fmt, "reader": reader, "channels": chans, "default_channel": None}
    try:
        out["default_channel"] = read_specimen(p).channel
    except InputError as exc:
        out["default_error"] = str(exc)
    return out


def convert_file(path, out, *, channel=None, size_m=None, z_range_m=None, level="none", overwrite=False):
    """Read one channel of a file and write it to ``out`` (heights as read unless ``level``).

    Parameters
    ----------
    path : str or os.PathLike
        Any format :func:`afmscan.io.read_specimen` reads.
    out : str or os.PathLike
        ``.npy`` (metres, no size), ``.gwy``, ``.gsf``, ``.tif`` (float32 metres with the size)
        or ``.png`` (16-bit, min..max with Gwyddion's scale keys: quantised to range / 65535).
    channel : str, optional
        Default: the file's height channel (see :func:`describe_file`).
    size_m, z_range_m : optional
        For files without a physical size / height unit (PNG/TIFF/NPY).
    level : str
        A levelling of :data:`afmscan.io.level.LEVELLING` before writing (default ``"none"``: as read).
    overwrite : bool
        Replace an existing ``out`` (``--force``).

    Returns
    -------
    dict
        What was read and written.
    """
    o = Path(out)
    if o.suffix.lower() not in CONVERT_EXTENSIONS:
        raise InputError(f"--out {o.name}: convert writes " + ", ".join(CONVERT_EXTENSIONS))
    check_choice("--level", level, LEVELLING)
    check_output(o, overwrite=overwrite, name="--out")
    spec = read_specimen(path, size_m=size_m, z_range_m=z_range_m, channel=channel)
    if level != "none":
        spec = Specimen(apply_levelling(spec.z_m, level), spec.x_size_m, spec.y_size_m, spec.source, spec.channel,
                        {**spec.metadata, "levelled": level})
    save_specimen(spec, o, overwrite=overwrite)
    return {"source": str(path), "channel": spec.channel, "out": str(o), "shape": list(spec.shape),
            "size_m": [spec.x_size_m, spec.y_size_m], "z_range_m": spec.z_range_m, "level": level,
            "format": spec.metadata.get("format")}
