"""Readers for files without height units or physical size: PNG, TIFF and NPY.

PNG/TIFF
    8- or 16-bit (also 1/2/4-bit PNG), grey, grey + alpha, RGB, RGBA or palette, decoded by Pillow
    (16-bit colour PNGs, which Pillow truncates to 8 bits, by imagecodecs from the ``formats`` extra);
    TIFF by tifffile. Colour is turned
    into luminance with the **Rec. 601** weights ``Y = 0.299 R + 0.587 G + 0.114 B`` (what PIL's
    ``convert("L")`` and most image tools use; a false-colour height image cannot be inverted this
    way: export heights in grey). Alpha is ignored. ``channel`` may pick ``"red"``, ``"green"`` or
    ``"blue"`` instead of ``"luminance"``.

    Heights use the **full scale of the bit depth**, as Gwyddion does both ways: its export of a
    height image maps the data's minimum to 0 and maximum to ``2**bits - 1`` and records
    ``Gwy::ZMin``/``Gwy::ZMax`` as the heights of 0 and of full scale; its pixmap import maps
    0 .. full scale linearly onto the z range the user types. So ``z = v / (2**bits - 1) *
    z_range_m`` (default 100 nm), which reproduces an exported height map and keeps the relative
    heights of an image that does not span its whole range (min-max stretching would not). A PNG
    with ``Gwy::ZMin``/``Gwy::ZMax`` (and ``Gwy::XReal``/``Gwy::YReal``, units ``Gwy::ZUnit``/
    ``Gwy::XYUnit``) text keys gets its heights and size from them (the file wins: ``z_range_m``
    and ``size_m`` are then ignored and noted in the metadata). Floating-point TIFFs have no
    full scale: their min-max is mapped onto ``0 .. z_range_m``.

    Physical size: ``size_m`` (width, height from the aspect ratio) or the default 5 um width.

NPY
    A 2-D floating-point array of heights in metres (``np.save``; no pickles); size from
    ``size_m`` or the default 5 um width. An array whose peak-to-peak exceeds 1 mm is refused as
    not being in metres (nanometres saved by mistake).
"""

from __future__ import annotations

import logging
import struct
import zlib
from pathlib import Path

import numpy as np

from .._shared.budget import Deadline, check_budget
from .._shared.errors import InputError
from .._shared.validate import MAX_PIXELS, check_shape
from .specimen import (check_pixels_budget, DEFAULT_Z_RANGE_M, Specimen, check_file_size, check_heights,
                       header_length, header_number, length_factor, physical_size, scaled_heights)
from PIL import Image
import json
import lzma
import math
import tifffile
import warnings

__all__ = ["read_png", "read_tiff", "read_npy", "REC601", "NPY_MAX_PTP_M"]

#: Rec. 601 luma weights used for RGB -> height.
REC601 = (0.299, 0.587, 0.114)
#: NPY heights with a larger peak-to-peak are taken as "not in metres" and refused.
NPY_MAX_PTP_M = 1e-3
_PNG_SIG = b"\x89PNG\r\n\x1a\n"
_COLOURS = ("luminance", "red", "green", "blue")
#: bytes fed to an inflater at a time (the time budget is checked between pieces)
_READ_CHUNK = 1 << 16


def _to_height_units(v, channel, name):
    """Image values (rows, cols[, samples]) -> one float64 plane, per ``channel``."""
    ch = (channel or "luminance").lower()
    if ch not in _COLOURS:
        raise InputError(f"{name}: unknown channel {channel!r} for an image; use one of "
                         + ", ".join(_COLOURS))
    v = np.asarray(v)
    if v.ndim == 2:
        if ch != "luminance":
            raise InputError(f"{name}: channel {channel!r} needs a colour image; this one is grey "
                             f"(use 'luminance' or no channel)")
        return v.astype(np.float64), "grey"
    samples = v.shape[2]
    if samples in (1, 2):  # grey, grey + alpha
        if ch != "luminance":
            raise InputError(f"{name}: channel {channel!r} needs a colour image; this one is grey")
        return v[..., 0].astype(np.float64), "grey"
    if samples not in (3, 4):
        raise InputError(f"{name}: {samples} samples per pixel; expected grey, RGB or RGBA")
    rgb = v[..., :3].astype(np.float64)
    if ch == "luminance":
        is_grey = bool(np.array_equal(v[..., 0], v[..., 1]) and np.array_equal(v[..., 1], v[..., 2]))
        return rgb @ np.array(REC601), ("rgb (grey)" if is_grey else "rgb (colour: luminance Rec. 601)")
    return rgb[..., _COLOURS.index(ch) - 1], f"rgb ({ch})"


def _image_specimen(p, plane, full_scale, size_m, z_range_m, channel, meta, gwy_keys=None):
    rows, cols = plane.shape
    meta.update({"full_scale": full_scale})
    gwy_keys = gwy_keys or {}
    if "Gwy::ZMin" in gwy_keys and "Gwy::ZMax" in gwy_keys:
        f = length_factor(gwy_keys.get("Gwy::ZUnit", "m"), f"{p.name} Gwy::ZUnit")
        zmin = header_number(gwy_keys["Gwy::ZMin"], p.name, "Gwy::ZMin") * f
        zmax = header_number(gwy_keys["Gwy::ZMax"], p.name, "Gwy::ZMax") * f
        z = scaled_heights(plane / full_scale, zmax - zmin, zmin, p.name, "Gwy::ZMin/Gwy::ZMax")
        meta["z_from"] = "Gwy::ZMin/ZMax"
        if z_range_m is not None:
            meta["z_range_m_ignored"] = z_range_m
    else:
        zr = DEFAULT_Z_RANGE_M if z_range_m is None else z_range_m
        z = plane / full_scale * zr
        meta["z_from"] = "default" if z_range_m is None else "argument"
        meta["z_range_full_scale_m"] = zr
    if "Gwy::XReal" in gwy_keys and "Gwy::YReal" in gwy_keys:
        f = length_factor(gwy_keys.get("Gwy::XYUnit", "m"), f"{p.name} Gwy::XYUnit")
        xs = header_length(gwy_keys["Gwy::XReal"], p.name, "Gwy::XReal", cols, f)
        ys = header_length(gwy_keys["Gwy::YReal"], p.name, "Gwy::YReal", rows, f)
        meta["size_from"] = "Gwy::XReal/YReal"
        if size_m is not None:
            meta["size_m_ignored"] = size_m if np.ndim(size_m) == 0 else list(np.ravel(size_m))
    else:
        xs, ys = physical_size(size_m, (rows, cols))
        meta["size_from"] = "default" if size_m is None else "argument"
    check_heights(z, p.name)
    name = channel or gwy_keys.get("Gwy::Title") or "luminance"
    return Specimen(z, xs, ys, str(p), name, meta)


# ----------------------------------------------------------------------------------------- PNG
def _png_chunks(data, name, deadline):
    """Yield (type, payload) of each chunk, checking structure and CRCs."""
    if data[:8] != _PNG_SIG:
        raise InputError(f"{name}: not a PNG file (bad signature); expected a PNG image")
    pos = 8
    while pos < len(data):
        if pos + 8 > len(data):
            raise InputError(f"{name}: truncated PNG (chunk header cut off at byte {pos})")
        length, ctype = struct.unpack(">I4s", data[pos:pos + 8])
        end = pos + 12 + length
        if end > len(data):
            raise InputError(f"{name}: truncated PNG ({ctype.decode('latin1')!r} chunk needs "
                             f"{length} bytes, file ends first)")
        payload = data[pos + 8:pos + 8 + length]
        crc = struct.unpack(">I", data[end - 4:end])[0]
        if zlib.crc32(ctype + payload) & 0xFFFFFFFF != crc:
            raise InputError(f"{name}: corrupt PNG (CRC mismatch in {ctype.decode('latin1')!r} chunk)")
        yield ctype, payload
        if ctype == b"IEND":
            return
        pos = end
        deadline.check()
    raise InputError(f"{name}: truncated PNG (no IEND chunk)")


def _png_header(p):
    """(width, height, bit_depth, colour_type, interlace) from the IHDR, reading 33 bytes."""
    with open(p, "rb") as fh:
        head = fh.read(33)
    if head[:8] != _PNG_SIG:
        raise InputError(f"{p.name}: not a PNG file (bad signature); expected a PNG image")
    if len(head) < 33 or head[12:16] != b"IHDR":
        raise InputError(f"{p.name}: truncated or corrupt PNG (no IHDR header)")
    w, h, depth, ctype, _comp, _filt, interlace = struct.unpack(">IIBBBBB", head[16:29])
    if depth not in (1, 2, 4, 8, 16) or ctype not in (0, 2, 3, 4, 6):
        raise InputError(f"{p.name}: corrupt PNG header (bit depth {depth}, colour type {ctype})")
    return w, h, depth, ctype, interlace


def _png_raw_bytes(w, h, depth, samples, interlace):
    """Bytes of filtered scan lines a PNG of this header inflates to (Adam7 passes if interlaced)."""
    def rows(width, height):
        return 0 if width == 0 or height == 0 else height * (1 + (width * depth * samples + 7) // 8)
    if not interlace:
        return rows(w, h)
    passes = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2), (0, 1, 1, 2))
    return sum(rows((w - x0 + dx - 1) // dx, (h - y0 + dy - 1) // dy) for x0, y0, dx, dy in passes)


def _check_png_inflation(p, idat, w, h, depth, samples, interlace, deadline):
    need = _png_raw_bytes(w, h, depth, samples, interlace)
    d = zlib.decompressobj()
    got = 0
    try:
        for part in idat:
            for at in range(0, len(part), _READ_CHUNK):
                got += len(d.decompress(part[at:at + _READ_CHUNK], need + 1 - got))
                if got > need or d.unconsumed_tail:
                    raise InputError(f"{p.name}: the PNG image data inflates beyond the {need} bytes its {w} x "
                                     f"{h} header needs (a decompression bomb); refused")
                deadline.check()
    except zlib.error as exc:
        raise InputError(f"{p.name}: corrupt PNG image data ({exc})") from None
    if got < need:
        raise InputError(f"{p.name}: truncated PNG image data ({got} of {need} bytes)")


def _decode_png16_colour(p, w, h, ctype):
    """A 16-bit grey+alpha/RGB/RGBA PNG, which Pillow truncates to 8 bits, through imagecodecs
    (libpng; in the ``formats`` extra). The output size is the header's, checked before."""
    try:
        import imagecodecs  # optional: the formats extra
    except ImportError:
        raise InputError(f"{p.name}: a 16-bit colour PNG (Pillow reads it only as 8 bits); install the "
                         f"formats extra (pip install 'afmscan[formats]') or save it as 16-bit greyscale") from None
    try:
        arr = imagecodecs.png_decode(p.read_bytes())
    except Exception as exc:   # imagecodecs raises its own PngError and others on corrupt data
        raise InputError(f"{p.name}: corrupt or truncated PNG image data ({type(exc).__name__})") from None
    samples = {2: 3, 4: 2, 6: 4}[ctype]
    if arr.shape[:2] != (h, w) or arr.dtype != np.uint16:
        raise InputError(f"{p.name}: corrupt PNG (decoded {arr.shape} {arr.dtype}, the header says {h} x {w} "
                         f"x {samples} 16-bit)")
    return arr.reshape(h, w, -1)


def read_png(path, size_m=None, z_range_m=None, channel=None):
    """Read a PNG height image (see the module docstring for the scaling rules)."""
    p = Path(path)
    check_file_size(p)
    w, h, depth, ctype, interlace = _png_header(p)
    check_shape((h, w), p.name)
    samples = {0: 1, 2: 3, 3: 4, 4: 2, 6: 4}[ctype]
    # decoded samples (2 bytes) + their float64 copies and the height plane (Pillow and imagecodecs
    # decode into exactly the header's size, so this bounds a decompression bomb)
    check_budget(h * w * (samples * 10 + 24), 0, f"{p.name} ({w} x {h} px, {samples} samples of {depth} bits)")
    meta = {"format": "png", "bit_depth": depth, "colour_type": ctype}
    # structure and CRCs first (so that truncation is reported as such), then the image data
    # inflated once with a bound: a PNG whose IDAT inflates beyond what its header needs is refused
    # before a decoder spends minutes or gigabytes on it
    deadline = Deadline(f"reading {p.name}")
    chunks = list(_png_chunks(p.read_bytes(), p.name, deadline))
    _check_png_inflation(p, [d for t, d in chunks if t == b"IDAT"], w, h, depth, samples, interlace, deadline)
    if depth == 16 and ctype in (2, 4, 6):
        arr = _decode_png16_colour(p, w, h, ctype)
        gwy_keys = {}
        for t, payload in chunks:
            if t == b"tEXt" and b"\0" in payload:
                k, v = payload.split(b"\0", 1)
                gwy_keys[k.decode("latin1")] = v.decode("latin1")
        full = 65535.0
    else:
        del chunks
        try:
            with Image.open(p) as im:
                im.load()
                gwy_keys = {k: v for k, v in getattr(im, "text", {}).items() if k.startswith("Gwy::")}
                if im.mode == "P" or im.mode == "PA":
                    im = im.convert("RGBA")
                arr = np.asarray(im)
        except (OSError, SyntaxError, ValueError, zlib.error) as exc:
            raise InputError(f"{p.name}: corrupt or truncated PNG ({str(exc).splitlines()[0]})") from None
        full = 1.0 if arr.dtype == np.bool_ else (65535.0 if depth == 16 else 255.0)
    gwy_keys = {k: v for k, v in gwy_keys.items() if k.startswith("Gwy::")}
    plane, kind = _to_height_units(arr, channel, p.name)
    meta["colour"] = kind
    if gwy_keys:
        meta["gwy_keys"] = gwy_keys
    return _image_specimen(p, plane, full, size_m, z_range_m, channel, meta, gwy_keys)


# ---------------------------------------------------------------------------------------- TIFF
#: TIFF compressions whose strips are checked by streaming inflation before tifffile decodes them
#: (tifffile uses Python's unbounded zlib/lzma when imagecodecs is absent)
_INFLATERS = {8: "zlib", 32946: "zlib", 34925: "lzma"}
#: compressions read: none, LZW, JPEG, deflate, PackBits, LZMA, Zstandard (tifffile decodes each
#: strip or tile into its declared size, or the inflation check bounds it); image codecs such as
#: JPEG 2000 or WebP decode to whatever size their own stream claims, so they are refused
_COMPRESSIONS = {1: "none", 5: "LZW", 7: "JPEG", 8: "deflate", 32946: "deflate", 32773: "PackBits",
                 34925: "LZMA", 50000: "Zstandard"}


def _segments(page):
    """``(count, decoded bytes of one strip or tile)`` the page's header declares."""
    n = int(np.prod(page.chunked, dtype=np.int64))
    return n, int(np.prod(page.chunks, dtype=np.int64)) * max(1, page.dtype.itemsize)


def _inflate_bounded(fh, n_bytes, kind, bound, deadline):
    """Inflate at most ``n_bytes`` read from ``fh`` in pieces; the decoded size (up to ``bound + 1``)."""
    d = zlib.decompressobj() if kind == "zlib" else lzma.LZMADecompressor()
    got, left = 0, n_bytes
    while left > 0 and got <= bound:
        piece = fh.read(min(left, _READ_CHUNK))
        if not piece:
            break
        left -= len(piece)
        out = d.decompress(piece, bound + 1 - got)
        got += len(out)
        if kind == "zlib":
            if d.unconsumed_tail:
                return bound + 1
            if d.eof:
                break
        elif d.eof:
            break
        elif not d.needs_input:
            return bound + 1
        deadline.check()
    return got


def _check_segments(p, page, deadline):
    """Bound what decoding the first page costs by what its header declares, across all its strips
    or tiles: each deflate/LZMA segment inflates to at most one segment's bytes (so the page to at
    most its declared size, however many strips share one blob), and the bytes read for the
    segments stay within the file and the decoded page. Nothing larger is allocated."""
    comp = int(getattr(page, "compression", 1))
    if comp not in _COMPRESSIONS:
        raise InputError(f"{p.name}: TIFF compression {comp} ({getattr(page.compression, 'name', comp)}) is not "
                         f"read; save it uncompressed, LZW, deflate or LZMA")
    n, seg = _segments(page)
    offsets, counts = list(page.dataoffsets)[:n], list(page.databytecounts)[:n]
    size = p.stat().st_size
    total_in = sum(int(c) for c in counts)
    if total_in > max(size, 2 * n * seg + (1 << 20)):
        raise InputError(f"{p.name}: the TIFF strips/tiles claim {total_in} bytes of data, more than the file "
                         f"({size} bytes) and the {n * seg} bytes of its decoded page; corrupt file")
    kind = _INFLATERS.get(comp)
    if kind is None:
        return
    total = 0
    with open(p, "rb") as fh:
        for i, (off, count) in enumerate(zip(offsets, counts)):
            fh.seek(int(off))
            try:
                got = _inflate_bounded(fh, int(count), kind, seg, deadline)
            except (zlib.error, lzma.LZMAError) as exc:
                raise InputError(f"{p.name}: corrupt TIFF data ({kind}: {exc})") from None
            total += got
            if got > seg:
                raise InputError(f"{p.name}: TIFF strip/tile {i} inflates beyond the {seg} bytes its header "
                                 f"declares (a decompression bomb); refused")
            deadline.check()
    if total > n * seg:         # cannot happen given the per-segment bound; kept as the page's rule
        raise InputError(f"{p.name}: the TIFF data inflate to {total} bytes, beyond the {n * seg} bytes of the "
                         f"page its header declares (a decompression bomb); refused")


def _decode_page(page, deadline):
    """``page.asarray()`` on one thread, with the time budget checked before each strip or tile."""
    decode = page.decode

    def timed(*args, **kwargs):
        deadline.check()
        return decode(*args, **kwargs)

    page.__dict__["decode"] = timed        # tifffile's decode is a cached_property: this instance's wins
    try:
        return page.asarray(maxworkers=1)
    finally:
        page.__dict__["decode"] = decode


def _tiff_first_page(p, tf, deadline, bad):
    """``(array, colour map or None, description, planar)`` of the first page, bounded (see
    :func:`_check_segments`) and within the time budget."""
    try:
        page = tf.pages.first          # not len(tf.pages): that walks every IFD of the file
    except Exception:                  # no first page to be found: nothing readable at all
        raise InputError(f"{p.name}: corrupt TIFF (no readable image in it)") from None
    try:
        shape = tuple(int(s) for s in page.shape)
        itemsize = page.dtype.itemsize
    except Exception as exc:
        raise bad(exc) from None
    if len(shape) < 2 or len(shape) > 3:
        raise InputError(f"{p.name}: TIFF image of shape {shape}; expected rows x columns [x samples]")
    planar = len(shape) == 3 and shape[0] in (3, 4) and shape[2] not in (1, 2, 3, 4)
    rows, cols = (shape[1], shape[2]) if planar else (shape[0], shape[1])
    check_shape((rows, cols), p.name)
    n_samples = int(np.prod(shape, dtype=np.int64)) // (rows * cols)
    if n_samples > 4:
        raise InputError(f"{p.name}: TIFF image of shape {shape} has {n_samples} samples per pixel; expected "
                         f"grey, RGB or RGBA")
    # the decoded page (tifffile decodes into the header's shape) and its float64 copies
    check_budget(rows * cols * (n_samples * (itemsize + 16) + 24), 0,
                 f"{p.name} ({cols} x {rows} px, {n_samples} samples of {page.dtype})")
    try:
        _check_segments(p, page, deadline)
        arr = _decode_page(page, deadline)
        cmap = page.colormap if int(page.photometric) == 3 else None
        description = page.description or ""
    except InputError:
        raise
    except Exception as exc:
        raise bad(exc) from None
    return arr, cmap, description, planar


def read_tiff(path, size_m=None, z_range_m=None, channel=None):
    """Read the first page of a TIFF height image (integer: full scale; float: min-max)."""
    p = Path(path)
    check_file_size(p)
    deadline = Deadline(f"reading {p.name}")

    def bad(exc):
        why = f"{type(exc).__name__}: {str(exc).splitlines()[0]}" if str(exc) else type(exc).__name__
        return InputError(f"{p.name}: corrupt or truncated TIFF ({why})")

    log = logging.getLogger("tifffile")
    level = log.level
    log.setLevel(logging.CRITICAL)  # its warnings about broken files become our one-line error
    try:
        try:
            tf = tifffile.TiffFile(p)
        except Exception as exc:  # tifffile raises many types on corrupt input
            raise bad(exc) from None
        with tf:
            arr, cmap, description, planar = _tiff_first_page(p, tf, deadline, bad)
    finally:
        log.setLevel(level)
    own = _afmscan_tiff_keys(description)
    if own is not None and arr.ndim == 2 and np.issubdtype(arr.dtype, np.floating):
        return _own_tiff_specimen(p, arr, own, size_m, z_range_m, channel)
    if planar and arr.ndim == 3:
        arr = np.moveaxis(arr, 0, -1)
    meta = {"format": "tiff", "dtype": str(arr.dtype)}
    if cmap is not None:  # palette image -> RGB (16-bit colour map)
        arr = np.moveaxis(np.asarray(cmap)[:, arr], 0, -1)
        meta["palette"] = True
    if arr.dtype == np.bool_:
        full = 1.0
    elif np.issubdtype(arr.dtype, np.integer):
        if np.issubdtype(arr.dtype, np.signedinteger):
            raise InputError(f"{p.name}: signed-integer TIFF ({arr.dtype}) has no defined full scale; "
                             f"save unsigned 8/16-bit, or floating point")
        full = float(np.iinfo(arr.dtype).max)
    elif np.issubdtype(arr.dtype, np.floating):
        full = None
    else:
        raise InputError(f"{p.name}: TIFF samples of type {arr.dtype}; expected unsigned integers or floats")
    with np.errstate(invalid="ignore", over="ignore"):     # NaN/inf samples: check_heights names them
        plane, kind = _to_height_units(arr, channel, p.name)
    meta["colour"] = kind
    if full is None:
        check_heights(plane, p.name)
        lo = float(plane.min())
        full = float(plane.max()) - lo
        plane = plane - lo
        meta["float_min_max"] = [lo, lo + full]
    return _image_specimen(p, plane, full, size_m, z_range_m, channel, meta)


#: ImageDescription key of the float TIFFs afmscan writes (heights in metres, with the size)
TIFF_KEY = "afmscan_height_map"


def _afmscan_tiff_keys(description):
    if TIFF_KEY not in description:
        return None
    try:
        d = json.loads(description)
    except ValueError:
        return None
    return d if isinstance(d, dict) and d.get(TIFF_KEY) == 1 else None


def _own_tiff_specimen(p, arr, keys, size_m, z_range_m, channel):
    """A float TIFF written by :func:`afmscan.io.writers.write_tiff`: heights and size as stored."""
    if "x_size_m" not in keys or "y_size_m" not in keys:
        raise InputError(f"{p.name}: corrupt afmscan TIFF description (needs x_size_m, y_size_m)")
    zf = length_factor(str(keys.get("z_unit", "m")), f"{p.name} z_unit")
    xs = header_length(keys["x_size_m"], p.name, "x_size_m", arr.shape[1])
    ys = header_length(keys["y_size_m"], p.name, "y_size_m", arr.shape[0])
    if channel not in (None, "height", keys.get("channel")):
        raise InputError(f"{p.name}: this TIFF holds one channel ({keys.get('channel', 'height')!r}); give no channel")
    z = scaled_heights(arr, zf, 0.0, p.name, "z_unit")
    check_heights(z, p.name)
    meta = {"format": "tiff", "dtype": str(arr.dtype), "z_from": "afmscan description", "size_from": "file"}
    if size_m is not None:
        meta["size_m_ignored"] = size_m if np.ndim(size_m) == 0 else list(np.ravel(size_m))
    if z_range_m is not None:
        meta["z_range_m_ignored"] = z_range_m
    return Specimen(z, xs, ys, str(p), str(keys.get("channel", "height")), meta)


# ----------------------------------------------------------------------------------------- NPY
def _npy_header(p):
    """(shape, dtype) from an .npy header, without reading or mapping the data."""
    fmt = np.lib.format
    try:
        with open(p, "rb") as fh, warnings.catch_warnings():
            warnings.simplefilter("ignore")          # numpy's note on Python 2 headers
            version = fmt.read_magic(fh)
            if version == (1, 0):
                shape, _fortran, dtype = fmt.read_array_header_1_0(fh)
            else:
                shape, _fortran, dtype = fmt.read_array_header_2_0(fh)
            offset = fh.tell()
    except Exception as exc:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{p.name}: not a valid .npy file ({why}); save heights with "
                         f"np.save(path, z_m)") from None
    if dtype.hasobject or dtype.fields is not None:
        raise InputError(f"{p.name}: .npy holds {dtype} (objects or records), not plain heights; "
                         f"save a float array with np.save(path, z_m)")
    need = math.prod(int(n) for n in shape) * dtype.itemsize
    have = p.stat().st_size - offset
    if have < need and len(shape) == 2 and 0 < shape[0] * shape[1] <= MAX_PIXELS:
        raise InputError(f"{p.name}: truncated .npy: {have} data bytes, shape {tuple(shape)} of {dtype} "
                         f"needs {need}")
    return tuple(shape), dtype


def read_npy(path, size_m=None, channel=None):
    """Read a 2-D ``.npy`` of heights in metres (size from ``size_m`` or the 5 um default)."""
    p = Path(path)
    if channel not in (None, "height"):
        raise InputError(f"{p.name}: an .npy file holds one channel; give no channel")
    shape, dtype = _npy_header(p)
    if len(shape) != 2:
        raise InputError(f"{p.name}: array has shape {shape}; expected a 2-D height map "
                         f"(rows x columns) in metres")
    check_shape(shape, p.name)
    check_pixels_budget(shape[0], shape[1], p.name)
    if not np.issubdtype(dtype, np.floating):
        raise InputError(f"{p.name}: array of dtype {dtype}; expected floating-point heights in metres")
    try:
        arr = np.load(p, mmap_mode="r", allow_pickle=False)
    except Exception as exc:
        raise InputError(f"{p.name}: corrupt or truncated .npy file ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    z = np.array(arr, dtype=np.float64)
    del arr
    with np.errstate(over="ignore", invalid="ignore"):
        ptp = float(z.max() - z.min()) if np.isfinite(z).all() else 0.0
    if NPY_MAX_PTP_M < ptp < float("inf"):
        raise InputError(f"{p.name}: heights span {ptp:.4g} (> 1 mm): .npy heights must be in metres "
                         f"(nanometres saved by mistake? divide by 1e9)")
    check_heights(z, p.name)
    xs, ys = physical_size(size_m, z.shape)
    meta = {"format": "npy", "size_from": "default" if size_m is None else "argument"}
    return Specimen(z, xs, ys, str(p), "height", meta)
