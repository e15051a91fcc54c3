"""Reader for Nanosurf ``.nid`` files (easyScan 2 / FlexAFM / CoreAFM).

Layout: an INI-style header (``[Section]`` then ``key=value`` lines; ``--`` lines are
comments), the two bytes ``#!``, then the binary data blocks in header order: for each group
``i`` of ``[DataSet]`` (``GroupCount``, ``Gr{i}-Count``) and each channel ``j``, the section named
by ``Gr{i}-Ch{j}`` (e.g. ``[DataSet-0:1]``) holds one block of ``Points`` x ``Lines`` samples of
``SaveBits`` bits (``SaveSign`` Signed/Unsigned, ``SaveOrder`` Intel = little-endian).

Scaling (as Gwyddion's ``ezdfile`` module and NSFopen): ``z = (raw + 2**(bits-1)) / 2**bits *
Dim2Range + Dim2Min`` for signed data (``raw / 2**bits * Dim2Range + Dim2Min`` unsigned), in
``Dim2Unit``; the width is ``Dim0Range`` and the height ``Dim1Range`` (so ``Points != Lines``
over a square area gives non-square pixels). Like Gwyddion, rows are flipped so that row 0 is
the top of the image (the file stores the first scanned, bottom line first); the shared
reference ``.npy`` files made with NSFopen keep the stored order, i.e. they equal
``np.flipud(spec.z_m)``.

Channels are named ``"<Frame>/<Dim2Name>"`` (``"Scan forward/Topography"``). Default: the
forward ``Topography`` (or ``Z-Axis``/``Z``/``Height``) channel; ``channel`` may give the full
name or just ``"Topography"`` (forward first). Channels not in a length unit (``Amplitude`` in V)
are refused.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .._shared.errors import InputError
from .._shared.validate import check_shape
from .specimen import (check_pixels_budget, Specimen, check_file_size, check_heights, header_length, header_number,
                       is_length_unit, length_factor, override_size, scaled_heights)

__all__ = ["read_nid", "nid_header"]

_MAX_HEADER = 4 << 20
_HEIGHT_NAMES = ("topography", "z-axis", "z", "height")


def _parse_ini(text, name):
    sections, cur = {}, None
    for raw in text.splitlines():
        line = raw.strip()
        if not line:
            continue
        if line.startswith("[") and line.endswith("]"):
            cur = sections.setdefault(line[1:-1], {})
            continue
        if cur is None:
            raise InputError(f"{name}: corrupt .nid header (text before the first [section])")
        if line.startswith("--"):
            continue
        if "=" not in line:
            raise InputError(f"{name}: corrupt .nid header line {line[:40]!r} (expected key=value)")
        k, v = line.split("=", 1)
        cur[k.strip()] = v.strip()
    return sections


def nid_header(p):
    """``(sections, blocks, data_offset)``: the parsed header and the data blocks in file order.

    Each block is a dict with ``name`` (``"Scan forward/Topography"``), ``section``, ``points``,
    ``lines``, ``bits``, ``signed``, ``order``, ``offset`` (from the data start) and the
    ``Dim*`` keys.
    """
    p = Path(p)
    with open(p, "rb") as fh:
        head = fh.read(_MAX_HEADER)
    if not head.startswith(b"[DataSet]"):
        raise InputError(f"{p.name}: not a Nanosurf .nid file (must start with [DataSet])")
    end = head.find(b"#!")
    if end < 0:
        raise InputError(f"{p.name}: truncated .nid (no '#!' data marker after the header)")
    sections = _parse_ini(head[:end].decode("utf-8", errors="replace"), p.name)
    ds = sections.get("DataSet", {})
    try:
        n_groups = int(ds.get("GroupCount", "0"))
    except ValueError:
        raise InputError(f"{p.name}: corrupt .nid header (GroupCount = {ds.get('GroupCount')!r})") from None
    # walk the Gr{i}-Ch{j} keys that exist, in (group, channel) order, instead of looping over the
    # counts: a hostile GroupCount of 1e9 in an 8 KB file then costs nothing
    present = {}
    for key, value in ds.items():
        m = re.fullmatch(r"Gr(\d+)-Ch(\d+)", key)
        if m:
            present[(int(m.group(1)), int(m.group(2)))] = value
    counts = {}
    blocks, offset = [], 0
    for (i, j) in sorted(present):
        if i >= n_groups:
            continue
        if i not in counts:
            try:
                counts[i] = int(ds.get(f"Gr{i}-Count", "0"))
            except ValueError:
                raise InputError(f"{p.name}: corrupt .nid header (Gr{i}-Count)") from None
        if j >= counts[i]:
            continue
        sec_name = present[(i, j)]
        sec = sections.get(sec_name)
        if sec is None:
            raise InputError(f"{p.name}: corrupt .nid header (Gr{i}-Ch{j} names missing section "
                             f"[{sec_name}])")
        try:
            b = {"section": sec_name, "points": int(sec["Points"]), "lines": int(sec["Lines"]),
                 "bits": int(sec.get("SaveBits", "16"))}
        except (KeyError, ValueError):
            raise InputError(f"{p.name}: corrupt .nid section [{sec_name}] (Points/Lines/SaveBits)") from None
        if b["bits"] not in (8, 16, 32) or b["points"] < 0 or b["lines"] < 0:
            raise InputError(f"{p.name}: .nid section [{sec_name}] has SaveBits {b['bits']}, "
                             f"Points {b['points']}, Lines {b['lines']}; supported: 8/16/32 bits")
        b["signed"] = sec.get("SaveSign", "Signed").lower() != "unsigned"
        b["order"] = "<" if sec.get("SaveOrder", "Intel").lower() == "intel" else ">"
        b["mode"] = sec.get("SaveMode", "Binary")
        frame = sec.get("Frame", ds.get(f"Gr{i}-Name", f"group {i}"))
        b["name"] = f"{frame}/{sec.get('Dim2Name', f'channel {j}')}"
        b["frame"], b["dim2name"] = frame, sec.get("Dim2Name", f"channel {j}")
        b["gwyddion_name"] = gwyddion_channel_name(frame, b["dim2name"])
        b.update({k: sec[k] for k in sec if k.startswith("Dim")})
        b["offset"] = offset
        offset += b["points"] * b["lines"] * b["bits"] // 8
        blocks.append(b)
    if not blocks:
        raise InputError(f"{p.name}: .nid header lists no data channels ([DataSet] Gr*-Ch*)")
    return sections, blocks, end + 2


def gwyddion_channel_name(frame, dim2name):
    """The title Gwyddion (and gwyddionpy) give a .nid channel: ``"<channel> <direction>"``.

    Gwyddion's Nanosurf module names a channel of the frame ``"Scan forward"`` by its quantity
    and the frame's last word, so afmscan's ``Scan forward/Topography`` is its
    ``Topography forward``; ``--channel`` accepts either.

    Examples
    --------
    >>> gwyddion_channel_name("Scan forward", "Z-Axis")
    'Z-Axis forward'
    """
    words = str(frame).split()
    return f"{dim2name} {words[-1]}" if len(words) > 1 else str(dim2name)


def _select(blocks, channel, name):
    names = [b["name"] for b in blocks]
    if channel is None:
        fwd = [b for b in blocks if "forward" in b["frame"].lower()] or blocks
        for cand in (fwd, blocks):
            hit = next((b for b in cand if b["dim2name"].lower() in _HEIGHT_NAMES), None)
            if hit:
                return hit
        hit = next((b for b in fwd if is_length_unit(b.get("Dim2Unit", ""))), None)
        if hit:
            return hit
        raise InputError(f"{name}: no height channel (Topography, Z-Axis or a length unit) among "
                         + ", ".join(repr(n) for n in names))
    want = str(channel).strip().lower()
    hit = next((b for b in blocks if want in (b["name"].lower(), b["gwyddion_name"].lower())), None)
    if hit is None:
        short = [b for b in blocks if b["dim2name"].lower() == want]
        short.sort(key=lambda b: "forward" not in b["frame"].lower())
        hit = short[0] if short else None
    if hit is None:
        raise InputError(f"{name}: no channel {channel!r}; channels are "
                         + ", ".join(f"{b['name']!r} (Gwyddion: {b['gwyddion_name']!r})" for b in blocks))
    return hit


def read_nid(path, size_m=None, channel=None):
    """Read one channel of a Nanosurf ``.nid`` file as a :class:`Specimen` in metres."""
    p = Path(path)
    size = check_file_size(p)
    sections, blocks, start = nid_header(p)
    b = _select(blocks, channel, p.name)
    rows, cols = b["lines"], b["points"]
    check_shape((rows, cols), f"{p.name} channel {b['name']!r}")
    check_pixels_budget(rows, cols, f"{p.name} channel {b['name']!r}")
    if b["mode"].lower() != "binary":
        raise InputError(f"{p.name}: channel {b['name']!r} has SaveMode {b['mode']!r}; only Binary is supported")
    need = sum(x["points"] * x["lines"] * x["bits"] // 8 for x in blocks)
    if size - start < need:
        raise InputError(f"{p.name}: truncated .nid: {size - start} data bytes after '#!', the "
                         f"{len(blocks)} channels of the header need {need}")

    where = f"{p.name} channel {b['name']!r}"

    def fnum(key, parse=header_number, *args):
        if key not in b:
            raise InputError(f"{where} has no {key}")
        return parse(b[key], where, key, *args)

    zf = length_factor(b.get("Dim2Unit", ""), f"{p.name} channel {b['name']!r}")
    z_range, z_min = fnum("Dim2Range"), fnum("Dim2Min")
    bits = b["bits"]
    dtype = np.dtype(f"{b['order']}{'i' if b['signed'] else 'u'}{bits // 8}")
    raw = np.fromfile(p, dtype=dtype, count=rows * cols, offset=start + b["offset"]).astype(np.float64)
    q = float(2 ** bits)
    z0 = q / 2 if b["signed"] else 0.0
    z = scaled_heights(raw + z0, z_range / q * zf, z_min * zf, where, "Dim2Range/Dim2Min")
    z = np.ascontiguousarray(z.reshape(rows, cols)[::-1])
    check_heights(z, where)
    xf = length_factor(b.get("Dim0Unit", "m"), f"{p.name} Dim0Unit")
    yf = length_factor(b.get("Dim1Unit", "m"), f"{p.name} Dim1Unit")
    meta = {"format": "nid", "section": b["section"], "channels": [x["name"] for x in blocks],
            "save_bits": bits, "save_sign": "Signed" if b["signed"] else "Unsigned",
            "dim2_range": z_range, "dim2_min": z_min, "dim2_unit": b.get("Dim2Unit"),
            "rows_flipped": True}
    info = sections.get("DataSet\\DataSetInfos\\Scan", {})
    for k in ("Scan direction", "Image size", "Rotation", "Date", "Time"):
        if k in info:
            meta[k.lower().replace(" ", "_")] = info[k]
    xs, ys = override_size(p, size_m, fnum("Dim0Range", header_length, cols, xf),
                           fnum("Dim1Range", header_length, rows, yf), (rows, cols), meta)
    return Specimen(z, xs, ys, str(p), b["name"], meta)
