"""Readers for Gwyddion's own formats: native ``.gwy`` (through gwyfile) and Simple Field ``.gsf``.

``.gwy``
    Decoded by :mod:`afmscan.io.gwy_container` (bounded and linear-time) into gwyfile's objects. The data field ``/N/data`` with the lowest ``N``, or the one whose ``/N/data/title`` is
    ``channel`` (case-insensitive; a number selects ``N``). Physical size from the field's
    ``xreal``/``yreal`` in ``si_unit_xy``; heights in ``si_unit_z`` converted to metres (``nm``,
    ``um``... are scaled; a non-length unit such as ``V`` is refused; a missing unit is taken as
    metres and noted in ``metadata["z_unit"]``).

``.gsf`` (Gwyddion Simple Field 1.0)
    ASCII header ``Gwyddion Simple Field 1.0`` then ``Key = Value`` lines (``XRes``, ``YRes``
    required; ``XReal``, ``YReal``, ``XYUnits``, ``ZUnits``, ``XOffset``, ``YOffset``, ``Title``
    optional), one to four NUL bytes padding the header to a multiple of 4 bytes, then exactly
    ``XRes * YRes`` little-endian float32 values, row by row from the top. gwyfile does not read
    it; this is our own reader. Missing ``XReal``/``YReal`` need ``size_m``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .._shared.errors import InputError
from .._shared.validate import check_shape
from .specimen import (check_pixels_budget, Specimen, check_file_size, check_heights, header_length, header_number,
                       header_whole, is_length_unit, length_factor, override_size, physical_size, scaled_heights)
from .gwy_container import read_gwy_container

__all__ = ["read_gwy", "read_gsf", "gwy_channels", "GSF_MAGIC"]

GSF_MAGIC = b"Gwyddion Simple Field 1.0"
_MAX_GSF_HEADER = 1 << 20


def _unit(obj, key):
    u = obj.get(key) if hasattr(obj, "get") else None
    if u is None:
        return None
    return str(u.get("unitstr", "")) if hasattr(u, "get") else str(u)


def gwy_channels(container):
    """``[(number, title, datafield), ...]`` of the image data fields of a loaded container."""
    out = []
    for key, val in container.items():
        m = re.fullmatch(r"/(\d+)/data", str(key))
        if m and getattr(val, "name", None) == "GwyDataField":
            n = int(m.group(1))
            out.append((n, str(container.get(f"/{n}/data/title", f"channel {n}")), val))
    return sorted(out, key=lambda t: t[0])


_HEIGHT_WORDS = ("topography", "height", "z")


def _is_heightish(title):
    words = re.split(r"[^a-z0-9]+", title.lower())
    return any(w in _HEIGHT_WORDS for w in words) or title.lower().startswith(("topography", "height"))


def gwy_channel_info(chans):
    """``[{name, field, shape, size, xy_unit, z_unit, height}, ...]`` of :func:`gwy_channels`' fields."""
    out = []
    for n, title, df in chans:
        z_unit, xy_unit = _unit(df, "si_unit_z") or "", _unit(df, "si_unit_xy") or ""
        shape, size = _lenient(df, ("yres", "xres"), header_whole), _lenient(df, ("xreal", "yreal"), header_number)
        out.append({"name": title, "field": f"/{n}/data", "shape": shape, "size": size,
                    "xy_unit": xy_unit, "z_unit": z_unit, "height": z_unit == "" or is_length_unit(z_unit)})
    return out


def _lenient(df, keys, parse):
    """``[parse(df[k]) ...]`` for a listing, or None when a value is missing or malformed."""
    try:
        return [parse(df[k], "", k) for k in keys]
    except (KeyError, InputError):
        return None


def select_gwy_channel(chans, channel, name):
    """``(number, title, datafield)``: the one titled ``channel`` (or numbered), else the first
    height channel (a length unit, a Topography/Height/Z title first)."""
    if channel is None:
        info = gwy_channel_info(chans)
        for ok in (lambda i, t: info[i]["height"] and _is_heightish(t), lambda i, t: info[i]["height"]):
            hit = next((c for i, c in enumerate(chans) if ok(i, c[1])), None)
            if hit is not None:
                return hit
        raise InputError(f"{name}: no height channel (one in a length unit) among "
                         + ", ".join(f"{c['name']!r} ({c['z_unit'] or 'no unit'})" for c in info))
    want = str(channel).strip().lower()
    hits = [c for c in chans if c[1].lower() == want or str(c[0]) == want]
    if not hits:
        raise InputError(f"{name}: no channel {channel!r}; channels are "
                         + ", ".join(f"{t!r} (/{n}/data)" for n, t, _ in chans))
    return hits[0]


def read_gwy(path, size_m=None, channel=None, name=None):
    """Read one data field of a Gwyddion ``.gwy`` file as a :class:`Specimen`.

    ``name`` names the file in messages (default: the file name).
    """
    p = Path(path)
    fname = name or p.name
    container = read_gwy_container(p, name=fname)          # bounded, linear; gwyfile's objects
    try:
        chans = gwy_channels(container)
    except Exception as exc:  # a malformed container (e.g. a title that is an object)
        raise InputError(f"{fname}: corrupt .gwy file ({type(exc).__name__})") from None
    if not chans:
        raise InputError(f"{fname}: no image data field (/N/data) in this .gwy file")
    num, title, df = select_gwy_channel(chans, channel, fname)
    where = f"{fname} /{num}/data"
    if "xres" not in df or "yres" not in df:
        raise InputError(f"{fname}: data field /{num}/data has no xres/yres")
    xres, yres = header_whole(df["xres"], where, "xres"), header_whole(df["yres"], where, "yres")
    check_shape((yres, xres), where)
    check_pixels_budget(yres, xres, where)
    raw = df.get("data", np.zeros(0))
    if not isinstance(raw, np.ndarray) or raw.dtype.kind not in "fiu":
        raise InputError(f"{where}: header data is {type(raw).__name__}, not an array of numbers (a double "
                         f"array): corrupt file")
    if raw.size != xres * yres:
        raise InputError(f"{fname}: data field /{num}/data holds {raw.size} values, not "
                         f"xres x yres = {xres} x {yres}: corrupt file")
    meta = {"format": "gwy", "field": f"/{num}/data", "title": title,
            "channels": [t for _, t, _ in chans]}
    z_unit = _unit(df, "si_unit_z")
    xy_unit = _unit(df, "si_unit_xy")
    meta["z_unit"] = z_unit if z_unit else "(none: metres assumed)"
    meta["xy_unit"] = xy_unit if xy_unit else "(none: metres assumed)"
    zf = length_factor(z_unit, f"{fname} channel {title!r}")
    xyf = length_factor(xy_unit, f"{fname} lateral size")
    z = scaled_heights(raw, zf, 0.0, f"{fname} channel {title!r}", "si_unit_z").reshape(yres, xres)
    check_heights(z, f"{fname} channel {title!r}")
    xreal, yreal = df.get("xreal"), df.get("yreal")
    if xreal is None or yreal is None:
        if size_m is None:
            raise InputError(f"{fname}: data field /{num}/data has no xreal/yreal; give the "
                             f"physical size (size_m)")
        xs, ys = physical_size(size_m, (yres, xres))
        meta["size_from"] = "argument"
    else:
        xs, ys = override_size(fname, size_m, header_length(xreal, where, "xreal", xres, xyf),
                               header_length(yreal, where, "yreal", yres, xyf), (yres, xres), meta)
    for k in ("xoff", "yoff"):
        if df.get(k) is not None:
            meta[k + "_m"] = header_number(df[k], where, k) * xyf
    return Specimen(z, xs, ys, str(p), title, meta)


def _gsf_header(p):
    with open(p, "rb") as fh:
        head = fh.read(_MAX_GSF_HEADER)
    if not head.startswith(GSF_MAGIC):
        raise InputError(f"{p.name}: not a Gwyddion Simple Field file (first line must be "
                         f"'Gwyddion Simple Field 1.0')")
    end = head.find(b"\0")
    if end < 0:
        raise InputError(f"{p.name}: truncated .gsf (no NUL padding after the header)")
    text = head[:end].decode("utf-8", errors="replace")
    fields = {}
    for line in text.splitlines()[1:]:
        line = line.strip()
        if not line:
            continue
        if "=" not in line:
            raise InputError(f"{p.name}: malformed .gsf header line {line[:40]!r} (expected 'Key = Value')")
        k, v = line.split("=", 1)
        fields[k.strip()] = v.strip()
    data_start = end + (4 - end % 4)  # 1..4 NULs to a multiple of 4
    pad = head[end:data_start]
    if len(pad) < data_start - end or pad.strip(b"\0"):
        raise InputError(f"{p.name}: corrupt .gsf (header padding is not 1-4 NUL bytes to a multiple of 4)")
    return fields, data_start


def read_gsf(path, size_m=None, channel=None):
    """Read a Gwyddion Simple Field ``.gsf`` file as a :class:`Specimen`."""
    p = Path(path)
    size = check_file_size(p)
    fields, start = _gsf_header(p)
    if channel not in (None, fields.get("Title"), "height"):
        raise InputError(f"{p.name}: a .gsf file holds one channel ({fields.get('Title', 'untitled')!r}); "
                         f"give no channel")

    def num(key, parse=header_number, required=False):
        if key not in fields:
            if required:
                raise InputError(f"{p.name}: .gsf header lacks {key}; it needs XRes and YRes")
            return None
        return parse(fields[key], p.name, key)

    xres, yres = num("XRes", header_whole, True), num("YRes", header_whole, True)
    check_shape((yres, xres), p.name)
    check_pixels_budget(yres, xres, p.name)
    need = 4 * xres * yres
    if size - start != need:
        what = "truncated" if size - start < need else "corrupt"
        raise InputError(f"{p.name}: {what} .gsf: {size - start} data bytes after the header, "
                         f"XRes x YRes = {xres} x {yres} needs {need}")
    z_unit, xy_unit = fields.get("ZUnits"), fields.get("XYUnits")
    title = fields.get("Title", "height")
    zf = length_factor(z_unit, f"{p.name} ZUnits")
    xyf = length_factor(xy_unit, f"{p.name} XYUnits")
    meta = {"format": "gsf", "z_unit": z_unit or "(none: metres assumed)",
            "xy_unit": xy_unit or "(none: metres assumed)", "header": fields}
    # the header first (its values name their key), then the data
    if "XReal" not in fields or "YReal" not in fields:
        if size_m is None:
            raise InputError(f"{p.name}: .gsf header lacks XReal/YReal; give the physical size (size_m)")
        xs, ys = physical_size(size_m, (yres, xres))
        meta["size_from"] = "argument"
    else:
        xs, ys = override_size(p, size_m, num("XReal", lambda v, w, k: header_length(v, w, k, xres, xyf)),
                               num("YReal", lambda v, w, k: header_length(v, w, k, yres, xyf)), (yres, xres), meta)
    raw = np.fromfile(p, dtype="<f4", count=xres * yres, offset=start)
    z = scaled_heights(raw, zf, 0.0, p.name, "ZUnits").reshape(yres, xres)
    check_heights(z, p.name)
    return Specimen(z, xs, ys, str(p), title, meta)
