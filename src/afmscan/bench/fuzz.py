"""A seeded mutator over small valid files of every format afmscan reads, and the loop that reads them.

Each reader's rule (issue 25): whatever the bytes, reading a file either succeeds or raises
:class:`~afmscan._shared.errors.InputError` (exit status 2 on the command line), within the
budget; any other exception, any warning and any read slower than :data:`SLOW_READ_S` is a
failure. The suite (``tests/io/test_fuzz_readers.py``) and ``afmscan bench fuzz`` share this.

Mutations (one to three per file, chosen by ``random.Random((seed, reader, index))`` so that a
failure is reproduced from its index): byte flips, truncation, a zeroed range, a duplicated
chunk of bytes, a text header value (any number in the first KiB) replaced by ``inf``, ``nan``,
``1e308``, ``-1``, ``0``, a huge integer or a string, and format-aware ones: a PNG chunk
duplicated or an ``IHDR``/``tEXt`` value replaced with its CRC recomputed, a TIFF tag's type,
count or value replaced, a ``.gwy`` component given another type or a hostile value (a double
``xres``, a string ``xreal``, a string-array ``data``...), an ``.npy`` header's shape or dtype
replaced, an ``.npz`` with hostile arrays.
"""

from __future__ import annotations

import io
import os
import random
import re
import struct
import tempfile
import time
import warnings
import zlib
from contextlib import contextmanager

import numpy as np
from .._shared.errors import InputError
from ..io.info import describe_file
from ..io.read import read_specimen
from ..io.samples import read_samples
from ..io.specimen import height_png_bytes, specimen_from_array
from ..io.writers import write_gsf, write_tiff
from PIL import Image
import tifffile

__all__ = ["READERS", "seed_files", "mutations", "read_target", "fuzz_reader", "SLOW_READ_S",
           "FUZZ_MAX_MEMORY", "HOSTILE_TEXT"]

#: The readers fuzzed, by name: the file extension of their seeds.
READERS = {"png": ".png", "tif": ".tif", "npy": ".npy", "gwy": ".gwy", "gsf": ".gsf", "mi_ascii": ".mi",
           "mi_binary": ".mi", "nid": ".nid", "npz": ".npz"}
#: A read slower than this (seconds) counts as a failure: the seeds are 8 x 8 to 16 x 16 pixels.
SLOW_READ_S = 2.0
#: Memory budget in force while fuzzing (``AFMSCAN_MAX_MEMORY``): a header asking for more is refused.
FUZZ_MAX_MEMORY = "256MiB"
#: Replacement header values.
HOSTILE_TEXT = (b"inf", b"-inf", b"nan", b"NaN", b"1e308", b"-1e308", b"1e-300", b"-1", b"0", b"1",
                b"2147483648", b"99999999999999999999999", b"4096", b"65536", b"abc", b"", b"1.5", b"0x10",
                b"1e", b"--", b"\xff\xfe", b"1" * 400)
_HOSTILE_FLOATS = (float("inf"), -float("inf"), float("nan"), 1e308, -1e308, -1.0, 0.0, 1e-300, 5e-324, 1e30)
_HOSTILE_INTS = (0, -1, 1, 2, 4096, 65536, 2 ** 31 - 1, -2 ** 31, 3)
_HOSTILE_U32 = (0, 1, 2, 3, 7, 0xFFFFFFFF, 0x7FFFFFFF, 0x10000, 4096, 65535)


# ------------------------------------------------------------------------------------ seed files
def _heights(rows=8, cols=8):
    yy, xx = np.mgrid[0:rows, 0:cols]
    return (np.sin(xx / 2.0) + np.cos(yy / 3.0)) * 5e-9 + 1e-9 * (xx % 3)


def _png_chunk(ctype, payload):
    return struct.pack(">I", len(payload)) + ctype + payload + struct.pack(">I", zlib.crc32(ctype + payload) & 0xFFFFFFFF)


def _gwy_serialise(type_name, comps):
    """Bytes of one GWYP object from ``[(name, code, value), ...]`` (nested objects as tuples)."""
    body = b""
    for name, code, value in comps:
        body += name.encode() + b"\0" + code.encode()
        if code == "o":
            body += _gwy_serialise(*value)
        elif code in "bc":
            body += bytes([int(value) & 0xFF])
        elif code == "i":
            body += struct.pack("<i", value)
        elif code == "q":
            body += struct.pack("<q", value)
        elif code == "d":
            body += struct.pack("<d", value)
        elif code == "s":
            body += value.encode() + b"\0"
        elif code == "D":
            body += struct.pack("<I", len(value)) + np.asarray(value, "<f8").tobytes()
        elif code == "I":
            body += struct.pack("<I", len(value)) + np.asarray(value, "<i4").tobytes()
        elif code == "S":
            body += struct.pack("<I", len(value)) + b"".join(v.encode() + b"\0" for v in value)
        else:
            raise ValueError(code)
    return type_name.encode() + b"\0" + struct.pack("<I", len(body)) + body


def _gwy_field(rows=8, cols=8):
    z = _heights(rows, cols)
    unit = ("GwySIUnit", [("unitstr", "s", "m")])
    return [("xres", "i", cols), ("yres", "i", rows), ("xreal", "d", 1e-6), ("yreal", "d", 1e-6),
            ("xoff", "d", 0.0), ("si_unit_xy", "o", unit), ("si_unit_z", "o", unit), ("data", "D", z.ravel())]


def _gwy_bytes(field):
    return b"GWYP" + _gwy_serialise("GwyContainer", [("/0/data/title", "s", "Height"),
                                                     ("/0/data", "o", ("GwyDataField", field))])


def _mi_bytes(binary):
    head = {"xPixels": "8", "yPixels": "8", "xLength": "1e-6", "yLength": "1e-6", "scanUp": "FALSE"}
    lines = ["fileType      Image"] + [f"{k:<14}{v}" for k, v in head.items()]
    for label, unit, rng in (("Topography", "um", "1.5"), ("Topography", "um", "1.5"), ("Deflection", "V", "10")):
        lines += [f"bufferLabel   {label}", f"trace         {'TRUE' if len(lines) < 10 else 'FALSE'}",
                  f"bufferUnit    {unit}", f"bufferRange   {rng}"]
    raw = (np.arange(3 * 64) % 97 - 48).astype("<i2") * 300
    if binary:
        return ("\n".join(lines) + "\ndata          BINARY\n").encode() + raw.tobytes()
    return ("\n".join(lines) + "\ndata          ASCII\n" + "\n".join(str(v) for v in raw) + "\n").encode()


def _nid_bytes():
    sec = ("Points=8\nLines=8\nSaveBits=16\nSaveSign=Signed\nSaveOrder=Intel\nSaveMode=Binary\n"
           "Dim0Range=1e-6\nDim0Unit=m\nDim1Range=1e-6\nDim1Unit=m\nDim2Range=1e-8\nDim2Min=-5e-9\n")
    head = ("[DataSet]\nVersion=2\nGroupCount=1\nGr0-Name=Scan forward\nGr0-Count=2\nGr0-Ch0=DataSet-0:1\n"
            "Gr0-Ch1=DataSet-0:2\n\n[DataSet-0:1]\nFrame=Scan forward\nDim2Name=Topography\nDim2Unit=m\n" + sec +
            "\n[DataSet-0:2]\nFrame=Scan forward\nDim2Name=Amplitude\nDim2Unit=V\n" + sec +
            "\n[DataSet\\DataSetInfos\\Scan]\n-- a comment\nRotation=0\n")
    data = ((np.arange(128) * 517) % 65536 - 32768).astype("<i2")
    return head.encode() + b"#!" + data.tobytes()


def _npz_bytes(compressed, **arrays):
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **arrays)
    return buf.getvalue()


def _npz_seed(compressed):
    mask = np.zeros((8, 8), bool)
    mask[::2, 1::3] = True
    return _npz_bytes(compressed, mask=mask, values=_heights()[mask])


def seed_files():
    """``{reader: [bytes of a small valid file, ...]}`` for every reader of :data:`READERS`."""
    spec = specimen_from_array(_heights(), 1e-6)
    rgb = io.BytesIO()
    Image.fromarray((np.arange(8 * 8 * 3).reshape(8, 8, 3) * 5 % 256).astype(np.uint8)).save(rgb, format="PNG")
    grey8 = io.BytesIO()
    Image.fromarray((np.arange(64).reshape(8, 8) * 3).astype(np.uint8)).save(grey8, format="PNG")
    tifs = []
    for kw in ({"compression": "zlib", "rowsperstrip": 2}, {"compression": "lzw", "rowsperstrip": 3},
               {"compression": None}, {"compression": "zlib", "tile": (16, 16)}):
        b = io.BytesIO()
        tifffile.imwrite(b, (np.arange(16 * 16).reshape(16, 16) * 251 % 65536).astype(np.uint16), **kw)
        tifs.append(b.getvalue())
    npy = io.BytesIO()
    np.save(npy, _heights())
    with tempfile.TemporaryDirectory(prefix="afmscan-fuzz-seed-") as tmp:
        write_tiff(os.path.join(tmp, "s.tif"), spec.z_m, 1e-6, 1e-6, "height")
        write_gsf(os.path.join(tmp, "s.gsf"), spec.z_m, 1e-6, 1e-6, "height")
        with open(os.path.join(tmp, "s.tif"), "rb") as fh:
            tifs.append(fh.read())
        with open(os.path.join(tmp, "s.gsf"), "rb") as fh:
            gsf = fh.read()
    return {"png": [height_png_bytes(spec), rgb.getvalue(), grey8.getvalue()], "tif": tifs,
            "npy": [npy.getvalue()], "gwy": [_gwy_bytes(_gwy_field())], "gsf": [gsf],
            "mi_ascii": [_mi_bytes(False)], "mi_binary": [_mi_bytes(True)], "nid": [_nid_bytes()],
            "npz": [_npz_seed(False), _npz_seed(True)]}


# ------------------------------------------------------------------------------- generic mutators
def _flip(d, r):
    b = bytearray(d)
    for _ in range(r.randint(1, 8)):
        i = r.randrange(len(b))
        b[i] ^= r.randint(1, 255)
    return bytes(b), "flip"


def _truncate(d, r):
    n = r.randrange(len(d))
    return d[:n], f"truncate {n}"


def _zero(d, r):
    a = r.randrange(len(d))
    n = r.randint(1, 64)
    return d[:a] + b"\0" * min(n, len(d) - a) + d[a + n:], f"zero {a}+{n}"


def _duplicate(d, r):
    a = r.randrange(len(d))
    b = min(len(d), a + r.choice((4, 16, 64, 256, 4096)))
    c = r.randrange(len(d) + 1)
    times = r.choice((1, 1, 2, 16))
    return d[:c] + d[a:b] * times + d[c:], f"duplicate {a}:{b} x{times} at {c}"


_NUMBER = re.compile(rb"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _text_value(d, r, window=1024):
    hits = [m for m in _NUMBER.finditer(d[:window])]
    if not hits:
        return _flip(d, r)
    m = r.choice(hits)
    v = r.choice(HOSTILE_TEXT)
    return d[:m.start()] + v + d[m.end():], f"value {m.group().decode(errors='replace')!r} -> {v[:20]!r}"


_GENERIC = (_flip, _truncate, _zero, _duplicate, _text_value)


# ------------------------------------------------------------------------- format-aware mutators
def _png_walk(d):
    out, pos = [], 8
    while pos + 12 <= len(d):
        n, t = struct.unpack(">I4s", d[pos:pos + 8])
        if pos + 12 + n > len(d):
            break
        out.append([t, d[pos + 8:pos + 8 + n]])
        pos += 12 + n
    return out


def _png_join(chunks):
    return b"\x89PNG\r\n\x1a\n" + b"".join(_png_chunk(t, p) for t, p in chunks)


def _png_aware(d, r):
    chunks = _png_walk(d)
    what = r.randrange(5)
    if what == 0:                                   # an IHDR field, CRC recomputed
        ihdr = bytearray(chunks[0][1])
        field = r.choice(((0, ">I"), (4, ">I"), (8, "B"), (9, "B"), (10, "B"), (11, "B"), (12, "B")))
        v = r.choice(_HOSTILE_U32) if field[1] == ">I" else r.choice((0, 1, 2, 3, 4, 6, 7, 8, 16, 255))
        struct.pack_into(field[1], ihdr, field[0], v & (0xFFFFFFFF if field[1] == ">I" else 0xFF))
        chunks[0][1] = bytes(ihdr)
        desc = f"IHDR[{field[0]}] = {v}"
    elif what == 1:                                 # a tEXt value
        text = [c for c in chunks if c[0] == b"tEXt"]
        if not text:
            return _png_aware(d, r)
        c = r.choice(text)
        k = c[1].split(b"\0", 1)[0]
        v = r.choice(HOSTILE_TEXT)
        c[1] = k + b"\0" + v
        desc = f"tEXt {k!r} = {v[:20]!r}"
    elif what == 2:                                 # a chunk duplicated
        i = r.randrange(len(chunks))
        chunks.insert(r.randrange(len(chunks) + 1), list(chunks[i]))
        desc = f"duplicate chunk {chunks[i][0]!r}"
    elif what == 3:                                 # a chunk dropped
        i = r.randrange(len(chunks))
        desc = f"drop chunk {chunks.pop(i)[0]!r}"
    else:                                           # IDAT replaced by a stream of another size
        idat = [c for c in chunks if c[0] == b"IDAT"]
        raw = zlib.decompress(b"".join(c[1] for c in idat))
        n = r.choice((0, 1, len(raw) - 1, len(raw) + 1, 2 * len(raw), 64 * len(raw)))
        new = zlib.compress((raw * (n // max(1, len(raw)) + 1))[:n])
        first = chunks.index(idat[0])
        chunks = [c for c in chunks if c[0] != b"IDAT"]
        chunks.insert(first, [b"IDAT", new])
        desc = f"IDAT inflating to {n} bytes"
    return _png_join(chunks), desc


def _tiff_aware(d, r):
    if d[:2] != b"II":
        return _flip(d, r)
    ifd = struct.unpack_from("<I", d, 4)[0]
    if ifd + 2 > len(d):
        return _flip(d, r)
    n = struct.unpack_from("<H", d, ifd)[0]
    if n == 0 or ifd + 2 + 12 * n > len(d):
        return _flip(d, r)
    i = r.randrange(n)
    at = ifd + 2 + 12 * i
    tag = struct.unpack_from("<H", d, at)[0]
    b = bytearray(d)
    part = r.randrange(3)
    if part == 0:
        v = r.choice((1, 2, 3, 4, 5, 7, 11, 12, 16, 0, 99))
        struct.pack_into("<H", b, at + 2, v)
        desc = f"tag {tag} type = {v}"
    elif part == 1:
        v = r.choice(_HOSTILE_U32)
        struct.pack_into("<I", b, at + 4, v)
        desc = f"tag {tag} count = {v}"
    else:
        v = r.choice(_HOSTILE_U32 + (8, 16, 32, 34925, 50000, 7, 5, 32773, 33003, 2, 3))
        struct.pack_into("<I", b, at + 8, v)
        desc = f"tag {tag} value = {v}"
    return bytes(b), desc


def _gwy_aware(d, r):
    field = _gwy_field()
    i = r.randrange(len(field))
    name, code, value = field[i]
    choice = r.randrange(4)
    if choice == 0:
        field[i] = (name, "d", r.choice(_HOSTILE_FLOATS))
    elif choice == 1:
        field[i] = (name, "i", r.choice(_HOSTILE_INTS))
    elif choice == 2:
        field[i] = (name, "s", r.choice(HOSTILE_TEXT).decode("latin1"))
    else:
        alt = r.choice((("S", ["1", "2"] * 32), ("I", list(range(64))), ("D", [r.choice(_HOSTILE_FLOATS)] * 64),
                        ("D", list(range(r.choice((0, 63, 65, 4096))))), ("q", 2 ** 40), ("b", 1),
                        ("o", ("GwySIUnit", [("unitstr", "s", r.choice(("V", "", "nm", "km", "xx")))])),
                        ("o", ("GwyFoo", [])), ("o", ("GwySIUnit", [("unitstr", "d", 1.0)]))))
        field[i] = (name, *alt)
    if r.random() < 0.2:
        del field[r.randrange(len(field))]
    return _gwy_bytes(field), f"field {name}: {code} -> {field[i][1] if i < len(field) else 'deleted'}"


_NPY_DESCR = ("'<f8'", "'<f4'", "'>f8'", "'<f2'", "'|O'", "'<U8'", "'<c16'", "'|V8'", "'<i4'", "'|b1'",
              "[('a', '<f8')]", "'<f16'", "'bogus'", "5", "'<M8[s]'")
_NPY_SHAPE = ("(8, 8)", "(64,)", "(8, 8, 1)", "()", "(0, 8)", "(100000, 100000)", "(-1, 8)", "(8, 9)", "(2**40, 2)",
              "(1, 1)", "(4096, 4096)", "(8.0, 8)", "'x'", "(99999999999999999999, 1)")


def _npy_aware(d, r):
    z = _heights()
    header = "{'descr': %s, 'fortran_order': %s, 'shape': %s, }" % (
        r.choice(_NPY_DESCR), r.choice(("False", "True", "1", "'x'")), r.choice(_NPY_SHAPE))
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (8, 8)})
    pad = 64 * ((len(header) + 11) // 64 + 1) - 10 - len(header)
    head = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header) + pad) + header.encode() + b" " * (pad - 1) + b"\n"
    body = z.tobytes()
    body = body[:r.choice((len(body), len(body) // 2, 0))]
    return head + body, f"npy header {header}"


def _npz_aware(d, r):
    mask = np.zeros((8, 8), bool)
    mask[::2, 1::3] = True
    choice = r.randrange(6)
    arrays = {"mask": mask, "values": _heights()[mask]}
    if choice == 0:
        arrays["mask"] = r.choice((mask.astype(np.uint8), mask[0], mask[None], np.zeros((0, 0), bool),
                                   np.array(["a"] * 4), np.ones((1, 1), bool)))
    elif choice == 1:
        arrays["values"] = r.choice((np.array(["x"] * 6), _heights(), np.zeros(3), np.full(6, np.inf),
                                     np.full(6, 1e308), np.zeros((2, 3)), np.array([1 + 2j] * 6),
                                     np.zeros(6, np.int64) - 2 ** 62, np.array(True)))
    elif choice == 2:
        del arrays[r.choice(("mask", "values"))]
    elif choice == 3:
        arrays["extra"] = np.zeros(r.choice((0, 5)))
    elif choice == 4:
        arrays = {"mask": np.ones((r.choice((0, 1, 2, 8, 3000)), r.choice((0, 1, 8, 5))), bool),
                  "values": np.zeros(r.choice((8, 64, 15000)))}
    else:
        arrays["values"] = _heights()[mask].astype(r.choice((np.float16, np.float32, np.uint8, np.bool_)))
    return _npz_bytes(r.random() < 0.5, **arrays), f"npz arrays {choice}"


_AWARE = {"png": _png_aware, "tif": _tiff_aware, "gwy": _gwy_aware, "npy": _npy_aware, "npz": _npz_aware}


def mutations(reader, n, seed=0, seeds=None):
    """Yield ``(index, description, bytes)`` of ``n`` mutated files for ``reader``.

    Mutation ``i`` depends only on ``(seed, reader, i)``: a failure is reproduced from its index.
    """
    seeds = seeds or seed_files()[reader]
    aware = _AWARE.get(reader)
    for i in range(n):
        r = random.Random(f"{seed}:{reader}:{i}")
        data = r.choice(seeds)
        descs = []
        for _ in range(r.choice((1, 1, 1, 2, 3))):
            if not data:
                break
            op = aware if aware is not None and r.random() < 0.5 else r.choice(_GENERIC)
            try:
                data, desc = op(data, r)
            except Exception:          # a format-aware mutator on bytes an earlier one broke
                data, desc = _flip(data, r)
            descs.append(desc)
        yield i, "; ".join(descs), data


# --------------------------------------------------------------------------------- the read loop
def read_target(path):
    """Read ``path`` as ``afmscan`` does: the specimen (or the samples of an ``.npz``), and the
    channel listing of ``afmscan info`` for formats with several channels."""
    p = str(path)
    if p.endswith(".npz"):
        return read_samples(p)
    error = None
    try:
        read_specimen(p)
    except InputError as exc:
        error = exc
    if p.endswith((".gwy", ".mi", ".nid")):
        describe_file(p)
    if error is not None:
        raise error


@contextmanager
def _budget_env(max_memory, max_time):
    old = {k: os.environ.get(k) for k in ("AFMSCAN_MAX_MEMORY", "AFMSCAN_MAX_TIME")}
    os.environ["AFMSCAN_MAX_MEMORY"] = max_memory
    os.environ["AFMSCAN_MAX_TIME"] = max_time
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def fuzz_reader(reader, n, seed=0, tmpdir=None, keep=None, max_failures=20):
    """Read ``n`` mutated files of ``reader`` in this process and count the outcomes.

    Parameters
    ----------
    reader : str
        A key of :data:`READERS`.
    n : int
        Mutated files to read.
    seed : int
        Seed of the mutations.
    tmpdir : str, optional
        Where the files are written (one at a time, under one name); default a temporary folder.
    keep : callable, optional
        ``keep(index, outcome, path)`` is called after each read (e.g. to copy a few files aside).
    max_failures : int
        Failures kept in the report (all are counted).

    Returns
    -------
    dict
        ``reader``, ``files``, ``ok``, ``user_error``, ``internal_error``, ``warning``, ``slow``,
        ``seconds``, ``slowest_s`` and ``failures`` (``[{index, mutation, outcome, error}]``).
    """
    counts = {"ok": 0, "user_error": 0, "internal_error": 0, "warning": 0, "slow": 0}
    failures, slowest = [], 0.0
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="afmscan-fuzz-", dir=tmpdir) as tmp, \
            _budget_env(FUZZ_MAX_MEMORY, "30s"):
        path = os.path.join(tmp, f"fuzz{READERS[reader]}")
        for i, desc, data in mutations(reader, n, seed):
            with open(path, "wb") as fh:
                fh.write(data)
            error = None
            t0 = time.perf_counter()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    read_target(path)
                    outcome = "ok"
                except InputError:
                    outcome = "user_error"
                except Exception as exc:   # the failure the fuzzer looks for
                    outcome, error = "internal_error", f"{type(exc).__name__}: {str(exc)[:200]}"
            dt = time.perf_counter() - t0
            slowest = max(slowest, dt)
            counts[outcome] += 1
            bad = [outcome] if outcome == "internal_error" else []
            if caught:
                counts["warning"] += 1
                bad.append("warning")
                error = error or f"{caught[0].category.__name__}: {str(caught[0].message)[:200]}"
            if dt > SLOW_READ_S:
                counts["slow"] += 1
                bad.append("slow")
                error = error or f"{dt:.1f} s"
            if bad and len(failures) < max_failures:
                failures.append({"index": i, "mutation": desc, "outcome": "+".join(bad), "error": error})
            if keep is not None:
                keep(i, outcome, path)
    return {"reader": reader, "files": n, **counts, "seconds": time.perf_counter() - t_all,
            "slowest_s": slowest, "failures": failures}
