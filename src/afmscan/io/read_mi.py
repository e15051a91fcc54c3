"""Reader for Agilent/Keysight (Molecular Imaging) PicoView ``.mi`` image files.

Layout (as read by Gwyddion's ``mifile`` module, which this follows): an ASCII header of lines
whose first 14 characters are the key and the rest the value (``fileType Image``, ``xPixels``,
``yPixels``, ``xLength``, ``yLength`` in metres...); each ``bufferLabel`` line opens a buffer
whose own keys follow (``trace``, ``bufferUnit``, ``bufferRange``); the line ``data ASCII``
(one integer per line), ``data BINARY`` (little-endian int16) or ``data BINARY_32``
(little-endian int32) ends the header, and the buffers follow one after the other, ``yPixels``
lines of ``xPixels`` values each.

Heights: ``raw / 2**15 * bufferRange`` (int16 and ASCII) or ``raw / 2**31 * bufferRange``
(``BINARY_32``) in ``bufferUnit`` (``um`` for Topography), converted to metres: full scale is
``bufferRange``, as in Gwyddion's ``mifile`` (which agrees for BINARY and BINARY_32) and Magni's
reader. (The Gwyddion converter bundled with gwyddionpy 0.1 scales ASCII files 1.379 times
larger than its own BINARY reading of the same numbers; afmscan keeps one scale for all modes.) The stored lines run from the bottom of the image up; like Gwyddion, the rows are flipped
so that row 0 is the top. Default channel: the first ``Topography`` buffer (trace); ``channel``
selects another by its label (``"Topography (retrace)"`` for a retrace buffer of the same label).
Buffers whose unit is not a length (``Raw Defl``, ``Sum``, ``Deflection`` are in V) are refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._shared.budget import check_budget
from .._shared.errors import InputError
from .._shared.validate import check_shape
from .specimen import (check_pixels_budget, Specimen, check_file_size, check_heights, header_length, header_number,
                       header_whole, is_length_unit, length_factor, override_size, physical_size,
                       scaled_heights)

__all__ = ["read_mi", "mi_header"]

_KEY_LEN = 14
_MAX_HEADER = 4 << 20
_HEIGHT_LABELS = ("topography", "height", "z")
#: ``data`` line value -> (mode, bytes per value, full-scale count)
_MODES = {"ASCII": ("ascii", None, 2.0 ** 15), "BINARY": ("binary", 2, 2.0 ** 15), "": ("binary", 2, 2.0 ** 15),
          "BINARY_32": ("binary_32", 4, 2.0 ** 31)}
#: memory of the ASCII parse per byte of text (a list of small bytes objects): for the budget
_ASCII_BYTES_PER_CHAR = 8


def mi_header(p):
    """``(globals, buffers, data_offset, mode)`` of a PicoView image file.

    ``buffers`` is a list of dicts (``label``, ``name``, ``unit``, ``range``, ``trace`` and the
    buffer's other keys); ``mode`` is ``"ascii"``, ``"binary"`` (int16) or ``"binary_32"``.
    """
    p = Path(p)
    with open(p, "rb") as fh:
        head = fh.read(_MAX_HEADER)
    if not head.startswith(b"fileType      Image"):
        if head.startswith(b"fileType      Spectroscopy"):
            raise InputError(f"{p.name}: a PicoView spectroscopy file, not an image; give an image .mi file")
        raise InputError(f"{p.name}: not a PicoView image file (first line must be 'fileType Image')")
    glob, buffers, cur = {}, [], None
    pos = 0
    while True:
        nl = head.find(b"\n", pos)
        if nl < 0:
            raise InputError(f"{p.name}: truncated .mi header (no 'data' line before the end of "
                             f"{'the first 4 MiB' if len(head) == _MAX_HEADER else 'the file'})")
        line = head[pos:nl].rstrip(b"\r").decode("latin1")
        pos = nl + 1
        key, value = line[:_KEY_LEN].strip(), line[_KEY_LEN:].strip()
        if key == "data":
            if value.upper() not in _MODES:
                raise InputError(f"{p.name}: unknown .mi data mode {value!r}; afmscan reads ASCII, BINARY "
                                 f"and BINARY_32")
            mode = _MODES[value.upper()][0]
            break
        if key == "bufferLabel":
            cur = {"label": value}
            buffers.append(cur)
            continue
        if not key or line.startswith(" "):
            continue
        (glob if cur is None else cur).setdefault(key, value)
    if not buffers:
        raise InputError(f"{p.name}: .mi header names no buffers (bufferLabel)")
    labels = [b["label"] for b in buffers]
    for b in buffers:
        b["unit"] = b.get("bufferUnit", "")
        try:
            b["range"] = float(b.get("bufferRange", "nan"))
        except ValueError:
            b["range"] = float("nan")
        b["trace"] = b.get("trace", "TRUE").upper() != "FALSE"
        b["name"] = b["label"] if (b["trace"] or labels.count(b["label"]) == 1) else f"{b['label']} (retrace)"
    return glob, buffers, pos, mode


def read_mi(path, size_m=None, channel=None):
    """Read one buffer of a PicoView ``.mi`` image file as a :class:`Specimen` in metres."""
    p = Path(path)
    size = check_file_size(p)
    glob, buffers, start, mode = mi_header(p)

    def gnum(key, parse=header_whole, *args):
        if key not in glob:
            raise InputError(f"{p.name}: .mi header lacks {key}")
        return parse(glob[key], p.name, key, *args)

    xres, yres = gnum("xPixels"), gnum("yPixels")
    check_shape((yres, xres), p.name)
    check_pixels_budget(yres, xres, p.name)
    names = [b["name"] for b in buffers]
    if channel is None:
        idx = next((i for i, b in enumerate(buffers) if b["label"].lower() in _HEIGHT_LABELS), None)
        if idx is None:
            idx = next((i for i, b in enumerate(buffers) if is_length_unit(b["unit"])), None)
        if idx is None:
            raise InputError(f"{p.name}: no height buffer (Topography, or any in a length unit) among "
                             + ", ".join(repr(n) for n in names))
    else:
        want = str(channel).strip().lower()
        idx = next((i for i, n in enumerate(names) if n.lower() == want), None)
        if idx is None:
            raise InputError(f"{p.name}: no buffer {channel!r}; buffers are " + ", ".join(repr(n) for n in names))
    buf = buffers[idx]
    zf = length_factor(buf["unit"], f"{p.name} buffer {buf['name']!r}")
    where = f"{p.name} buffer {buf['name']!r}"
    if "bufferRange" not in buf:
        raise InputError(f"{where} has no bufferRange; cannot scale its heights")
    if not header_number(buf["bufferRange"], where, "bufferRange") > 0:
        raise InputError(f"{where}: header bufferRange = {buf['bufferRange']!r} is not positive; cannot scale "
                         f"its heights")
    n_px = xres * yres
    _, width, full_scale = next(v for v in _MODES.values() if v[0] == mode)
    if mode != "ascii":
        need = width * n_px * len(buffers)
        if size - start < need:
            raise InputError(f"{p.name}: truncated .mi: {size - start} data bytes, {len(buffers)} buffers "
                             f"of {xres} x {yres} int{8 * width} need {need}")
        raw = np.fromfile(p, dtype=f"<i{width}", count=n_px, offset=start + width * n_px * idx)
    else:
        check_budget((size - start) * _ASCII_BYTES_PER_CHAR, 0, f"{p.name} ({size - start} bytes of ASCII data)")
        with open(p, "rb") as fh:
            fh.seek(start)
            tokens = fh.read().split()
        need = n_px * len(buffers)
        if len(tokens) < need:
            raise InputError(f"{p.name}: truncated .mi: {len(tokens)} ASCII values, {len(buffers)} buffers "
                             f"of {xres} x {yres} need {need}")
        try:
            raw = np.array(tokens[n_px * idx:n_px * (idx + 1)]).astype(np.int64)
        except (ValueError, OverflowError):
            raise InputError(f"{p.name}: corrupt .mi: non-integer values in the ASCII data of buffer "
                             f"{buf['name']!r}") from None
    z = scaled_heights(raw, buf["range"] / full_scale * zf, 0.0, where, "bufferRange").reshape(yres, xres)[::-1]
    check_heights(z, where)
    meta = {"format": "mi", "data_mode": mode, "buffers": names, "buffer_unit": buf["unit"],
            "buffer_range": buf["range"], "trace": buf["trace"], "rows_flipped": True,
            "scan_up": glob.get("scanUp"), "date_acquired": glob.get("dateAcquired"),
            "mode": glob.get("mode")}
    if "xLength" in glob and "yLength" in glob:
        xs, ys = override_size(p, size_m, gnum("xLength", header_length, xres), gnum("yLength", header_length, yres),
                               (yres, xres), meta)
    else:
        # some PicoView exports (BINARY_32 among them) carry no physical size: the heights are
        # still good; the size is the caller's (``--size``) or the default width, as for a PNG
        xs, ys = physical_size(size_m, (yres, xres))
        meta["size_from"] = "default" if size_m is None else "argument"
    return Specimen(np.ascontiguousarray(z), xs, ys, str(p), buf["name"], meta)
