"""Every bad input gets one line on stderr naming the problem, exit status 2, no traceback,
and nothing written.

``python tests/cli/test_bad_input.py`` prints the table of cases and messages that
``docs/errors.md`` shows.
"""

import pathlib
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main


def _npy(tmp, name, z):
    p = tmp / name
    np.save(p, z)
    return p


def _write(tmp, name, data):
    p = tmp / name
    p.write_bytes(data)
    return p


def _huge_npy(tmp):
    """A .npy whose header claims 100 000 x 100 000 float64 (80 GB) but holds no data."""
    p = tmp / "huge.npy"
    with open(p, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (100_000, 100_000)})
    return p


def _good(tmp):
    yy, xx = np.mgrid[0:32, 0:32]
    return _npy(tmp, "good.npy", -20e-9 * (((xx % 8) < 4) & ((yy % 8) < 4)))


def _bad_model(tmp, kind):
    from afmscan.stage import npxy100a, save_model
    from afmscan.stage.axis import AxisModel
    from afmscan.stage.model import assemble_stage

    p = tmp / f"{kind}.npz"
    if kind == "dims":
        np.savez(p, A=np.eye(5), B=np.ones((5, 2)), C=np.ones((2, 5)), Ts=4e-5,
                 orders=np.array([12, 16]), delay_samples=np.array([10, 10]))
        return p
    m = npxy100a()
    x = m.axis("x")
    A = np.array(x.A)
    A[0, 0] = 1.05
    save_model(assemble_stage((AxisModel("x", A, x.B, x.C, 10, x.Ts_s), m.axis("y")), 0.198), p)
    return p


def _csv(tmp, name, text):
    p = tmp / name
    p.write_text(text)
    return p


# ---- hostile files of issue 15, each small and made here --------------------------------------
def _zeros_deflate(n_bytes, prefix=b"", raw=False):
    """A deflate stream (zlib, or raw with ``raw``) that inflates to ``prefix`` and ``n_bytes`` zeros,
    built in milliseconds: one 16 MiB block of zeros compressed once, flushed to a byte boundary
    with a dictionary reset, and repeated (the trailing checksum is not computed: the readers must
    refuse or stop long before it)."""
    import zlib

    c = zlib.compressobj(9, zlib.DEFLATED, -15 if raw else 15)
    block = 1 << 24
    head = c.compress(prefix) + c.compress(b"\0" * block) + c.flush(zlib.Z_FULL_FLUSH)
    seg = c.compress(b"\0" * block) + c.flush(zlib.Z_FULL_FLUSH)
    return head + seg * max(0, n_bytes // block - 1) + c.flush()


def _mi(tmp, name, **header):
    """A tiny PicoView .mi (ASCII, 4 x 4, one Topography buffer) with header values replaced."""
    h = {"xPixels": "4", "yPixels": "4", "xLength": "1e-6", "yLength": "1e-6", **header}
    lines = ["fileType      Image"] + [f"{k:<14}{v}" for k, v in h.items()] + [
        "bufferLabel   Topography", "trace         TRUE", "bufferUnit    um", "bufferRange   1.0", "data          ASCII"]
    vals = "\n".join(str(v) for v in range(-8, 8))
    return _write(tmp, name, ("\n".join(lines) + "\n" + vals + "\n").encode())


def _nid_groupcount(tmp):
    """An 8 KB .nid whose GroupCount asks for a billion groups (looped > 60 s before issue 15)."""
    head = ("[DataSet]\nVersion=2\nGroupCount=1000000000\nGr0-Count=1\nGr0-Ch0=DataSet-0:1\n\n"
            "[DataSet-0:1]\nFrame=Scan forward\nPoints=4\nLines=4\nSaveBits=16\nDim0Range=1e-6\n"
            "Dim1Range=1e-6\nDim2Range=1e-8\nDim2Min=0\nDim2Unit=m\nDim2Name=Topography\n")
    head += "--" + "x" * (8000 - len(head)) + "\n"
    data = np.arange(16, dtype="<i2") * 100
    return _write(tmp, "groups.nid", head.encode() + b"#!" + data.tobytes())


def _gwy_strings_bomb(tmp):
    """A 33-byte .gwy whose string array claims 4e9 items (gwyfile 0.3 reaches 5 GB on it)."""
    body = b"s\0S" + (0xFFFFFFF0).to_bytes(4, "little")
    obj = b"GwyContainer\0" + len(body).to_bytes(4, "little") + body
    return _write(tmp, "bomb.gwy", b"GWYP" + obj + b"\0" * max(0, 33 - 4 - len(obj)))


def _gwy_many(tmp, n=320_000):
    """A 4 MB .gwy of 320 000 tiny components (gwyfile 0.3 parses it in quadratic time)."""
    comps = b"".join(b"k%d\0i" % i + (i % 1000).to_bytes(4, "little") for i in range(n))
    return _write(tmp, "many.gwy", b"GWYP" + b"GwyContainer\0" + len(comps).to_bytes(4, "little") + comps)


def _png_bomb(tmp, colour=True):
    """A 2 MB PNG whose IDAT inflates to 2 GB, far beyond what its 64 x 64 header needs."""
    import struct
    import zlib

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    idat = _zeros_deflate(1 << 31)
    ihdr = struct.pack(">IIBBBBB", 64, 64, 16, 2 if colour else 0, 0, 0, 0)
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")
    return _write(tmp, "bomb.png", data)


def _tiff_bomb(tmp, inflate=1 << 31):
    """A 2 MB TIFF whose one deflate strip inflates to 2 GB; its header needs 8 KB (64 x 64 uint16)."""
    import struct

    import tifffile

    p = tmp / "bomb.tif"
    a = (np.arange(64 * 64).reshape(64, 64) % 251).astype(np.uint16)
    tifffile.imwrite(p, a, compression="zlib", rowsperstrip=64)
    with tifffile.TiffFile(p) as tf:
        tags = tf.pages[0].tags
        pos = (tags["StripOffsets"].valueoffset, tags["StripByteCounts"].valueoffset)
        fmt = ["<H" if tags[k].dtype in (3, "SHORT") or str(tags[k].dtype).endswith("SHORT") else "<I"
               for k in ("StripOffsets", "StripByteCounts")]
    blob = _zeros_deflate(inflate, prefix=a.tobytes())
    with open(p, "r+b") as fh:
        fh.seek(0, 2)
        off = fh.tell()
        fh.write(blob)
        for at, f, v in zip(pos, fmt, (off, len(blob))):
            fh.seek(at)
            fh.write(struct.pack(f, v))
    return p


def _mask_bomb(tmp, rows=60_000, cols=60_000):
    """A 3.5 MB .npz whose boolean 'mask' inflates to 3.6 GB (60 000 x 60 000), written as a zip by
    hand so that nothing of that size is ever made here (the CRC is left 0: afmscan must refuse from
    the .npy header, before inflating a byte of the data)."""
    import io
    import struct

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "|b1", "fortran_order": False, "shape": (rows, cols)})
    header = buf.getvalue()
    size = len(header) + rows * cols
    comp = _zeros_deflate(rows * cols, prefix=header, raw=True)
    vals = io.BytesIO()
    np.lib.format.write_array(vals, np.zeros(1))
    members = [(b"mask.npy", 8, 0, comp, size), (b"values.npy", 0, 0, vals.getvalue(), len(vals.getvalue()))]
    import zlib

    members[1] = (b"values.npy", 0, zlib.crc32(vals.getvalue()), vals.getvalue(), len(vals.getvalue()))
    out, central = io.BytesIO(), b""
    for name, method, crc, data, usize in members:
        off = out.tell()
        out.write(struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, method, 0, 0x21, crc, len(data), usize,
                              len(name), 0) + name + data)
        central += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, method, 0, 0x21, crc, len(data), usize,
                               len(name), 0, 0, 0, 0, 0, off) + name
    cd_off = out.tell()
    out.write(central + struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, 2, 2, len(central), cd_off, 0))
    return _write(tmp, "mask.npz", out.getvalue())


def _npz(tmp, name, **arrays):
    p = tmp / name
    np.savez(p, **arrays)
    return p


def _frf(tmp, name, obj):
    import json

    return _write(tmp, name, json.dumps(obj).encode())


def _deep_json(tmp):
    return _write(tmp, "deep.json", b"[" * 100_000 + b"]" * 100_000)


def _readonly_dir(tmp):
    d = tmp / "ro"
    d.mkdir()
    d.chmod(0o500)
    return d


def _dangling(tmp):
    (tmp / "gone").symlink_to(tmp / "nowhere")
    return tmp / "gone"


def _gsf_file(tmp, name, header, data=b""):
    h = b"Gwyddion Simple Field 1.0\n" + header
    return _write(tmp, name, h + b"\0" * (4 - len(h) % 4) + data)


def _fifo(tmp, name):
    import os

    os.mkfifo(tmp / name)
    return tmp / name


# (what, how to build the arguments from a temporary folder, a word the message must contain)
CASES = [
    ("missing file", lambda t: ["image", str(t / "nope.png"), "--out", str(t / "o")], "no such file"),
    ("unsupported extension", lambda t: ["image", str(_write(t, "x.xyz", b"123")), "--out", str(t / "o")],
     "xyz"),
    ("corrupt PNG", lambda t: ["image", str(_write(t, "bad.png", b"\x89PNG\r\n\x1a\nxxxx")), "--out", str(t / "o")],
     "PNG"),
    ("corrupt TIFF", lambda t: ["image", str(_write(t, "bad.tif", b"II*\x00garbage")), "--out", str(t / "o")],
     "TIFF"),
    ("truncated GWY", lambda t: ["image", str(_write(t, "bad.gwy", b"GWYPxxxx")), "--out", str(t / "o")], "gwy"),
    ("corrupt GSF", lambda t: ["image", str(_write(t, "bad.gsf", b"Gwyddion Simple Field 1.0\nXRes = 4\n")),
                              "--out", str(t / "o")], "gsf"),
    ("corrupt MI", lambda t: ["image", str(_write(t, "bad.mi", b"fileType Spectroscopy\n")), "--out", str(t / "o")],
     "mi"),
    ("corrupt NID", lambda t: ["image", str(_write(t, "bad.nid", b"[DataSet]\nVersion=2\n")), "--out", str(t / "o")],
     "nid"),
    ("NaN heights", lambda t: ["image", str(_npy(t, "nan.npy", np.full((32, 32), np.nan))), "--out", str(t / "o")],
     "NaN"),
    ("infinite heights", lambda t: ["image", str(_npy(t, "inf.npy", np.where(np.eye(32) > 0, np.inf, 0.0))),
                                   "--out", str(t / "o")], "infinite"),
    ("constant image", lambda t: ["image", str(_npy(t, "flat.npy", np.zeros((32, 32)))), "--out", str(t / "o")],
     "constant"),
    ("1 x N image", lambda t: ["image", str(_npy(t, "line.npy", np.random.default_rng(0).random((1, 64)) * 1e-9)),
                              "--out", str(t / "o")], "1 x 64"),
    ("enormous image", lambda t: ["image", str(_huge_npy(t)), "--out", str(t / "o")], "100000"),
    ("fraction 0", lambda t: ["image", str(_good(t)), "--fraction", "0", "--out", str(t / "o")], "fraction"),
    ("fraction > 1", lambda t: ["image", str(_good(t)), "--fraction", "1.5", "--out", str(t / "o")], "fraction"),
    ("negative size", lambda t: ["image", str(_good(t)), "--size", "-5um", "--out", str(t / "o")], "size"),
    ("zero size", lambda t: ["plan", "--size", "0um"], "size"),
    ("unknown unit", lambda t: ["image", str(_good(t)), "--size", "5parsec", "--out", str(t / "o")], "parsec"),
    ("unknown pattern", lambda t: ["image", str(_good(t)), "--pattern", "hilbert", "--out", str(t / "o")], "hilbert"),
    ("unknown method", lambda t: ["image", str(_good(t)), "--recon", "magic", "--out", str(t / "o")], "magic"),
    ("fraction a path cannot reach", lambda t: ["image", str(_good(t)), "--pattern", "spiral", "--fraction", "0.9",
                                                "--out", str(t / "o")], "at most"),
    # 50 um over 32 px: the stage's 17.5 mm/s comes before the 2-pixels-per-sample sampling limit
    ("path faster than the stage", lambda t: ["image", str(_good(t)), "--size", "50um", "--pattern", "lissajous",
                                              "--line-rate", "500Hz", "--out", str(t / "o")], "faster than the stage"),
    ("frame time of a target pattern", lambda t: ["image", str(_good(t)), "--pattern", "random", "--frame-time",
                                                  "2s", "--out", str(t / "o")], "frame-time"),
    ("compare: unknown pattern", lambda t: ["compare", str(_good(t)), "--patterns", "spiral,hilbert", "--out",
                                            str(t / "o"), "--scheduler", "synchronous"], "hilbert"),
    ("bad shape", lambda t: ["plan", "--shape", "axb"], "shape"),
    ("model of wrong dimensions", lambda t: ["step", "--model", str(_bad_model(t, "dims"))], "expected A"),
    ("unstable model", lambda t: ["step", "--model", str(_bad_model(t, "unstable"))], "unstable"),
    ("tuning without a solution", lambda t: ["tune", "--weighting", "inverse-optimal", "--freq-scale", "0.5",
                                             "--horizons", "12", "--weights", "1000", "--out", str(t / "tune")],
     "inverse optimal"),
    ("step beyond the travel", lambda t: ["step", "--amplitude", "80um"], "travel"),
    ("existing output folder", lambda t: (t / "exists").mkdir() or
     ["image", str(_good(t)), "--out", str(t / "exists")], "--force"),
    ("samples CSV without heights", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col\n1,2\n")),
                                               "--shape", "8x8", "--out", str(t / "r.npy")], "height"),
    ("samples outside the image", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col,height\n1,20,1e-9\n")),
                                             "--shape", "8x8", "--out", str(t / "r.npy")], "outside"),
    ("NaN sample heights", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col,height\n1,2,nan\n2,2,1e-9\n")),
                                      "--shape", "8x8", "--out", str(t / "r.npy")], "NaN"),
    ("unknown export target", lambda t: ["export", "--target", "vhdl", "--out", str(t / "e")], "target"),
    ("export into an existing folder", lambda t: (t / "e").mkdir() or ["export", "--out", str(t / "e")], "--force"),
    # the default's tables (kappa 16.6) fit down to 6 bits: Q2.2's 5 bits cannot hold the scaled state
    ("fixed-point word too small for the tables", lambda t: ["export", "--out", str(t / "e"), "--fixed", "Q2.2"],
     "too small"),
    # at kappa 5 900 a 12-bit I - H/L is no longer positive definite (mu/L below its rounding)
    ("fixed-point word too small for the Hessian", lambda t: ["export", "--out", str(t / "e"), "--tuning",
                                                               "paper-contrast", "--fixed", "Q2.10"], "positive definite"),
    ("fixed-point word over 32 bits", lambda t: ["export", "--out", str(t / "e"), "--fixed", "Q3.40"], "32"),
    ("malformed Q-format", lambda t: ["export", "--out", str(t / "e"), "--fixed", "3.28"], "Qm.n"),
    ("FRF file without the channel", lambda t: ["identify", str(_write(t, "f.json", b'{"freqs_Hz": [1, 2]}'))],
     "channel"),
    # ---- issue 15: exit 1 that should be exit 2 ----
    (".mi with xPixels = inf", lambda t: ["image", str(_mi(t, "inf.mi", xPixels="inf")), "--out", str(t / "o")],
     "xPixels"),
    ("CSV field over the size limit", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col,height\n" + "1" * 200_000
                                                                      + ",1,1e-9\n")),
                                               "--shape", "8x8", "--out", str(t / "r.npy")], "line 2"),
    ("model .npz with scalar matrices", lambda t: ["step", "--model", str(_npz(
        t, "m.npz", A=1.0, B=2.0, C=3.0, Ts=4e-5, orders=np.array([12]), delay_samples=np.array([10])))], "matrices"),
    ("model .npz with text orders", lambda t: ["step", "--model", str(_npz(
        t, "m.npz", A=np.eye(2), B=np.ones((2, 1)), C=np.ones((1, 2)), Ts=4e-5, orders=np.array(["a"]),
        delay_samples=np.array([1])))], "orders"),
    ("model .npz with Ts of two values", lambda t: ["step", "--model", str(_npz(
        t, "m.npz", A=np.eye(2), B=np.ones((2, 1)), C=np.ones((1, 2)), Ts=np.array([4e-5, 1.0]), orders=np.array([1]),
        delay_samples=np.array([1])))], "'Ts'"),
    ("FRF JSON that is a list", lambda t: ["identify", str(_frf(t, "f.json", [1, 2, 3]))], "JSON object"),
    ("FRF JSON nested 100000 deep", lambda t: ["identify", str(_deep_json(t))], "deep.json"),
    ("dangling --out link", lambda t: ["tune", "--horizons", "12", "--weights", "1", "--scheduler", "synchronous",
                                       "--out", str(_dangling(t))], "dangling"),
    ("--duration 1e999s", lambda t: ["step", "--duration", "1e999s"], "finite"),
    # ---- issue 15: resource bombs and hangs, refused up front ----
    ("33-byte .gwy claiming 4e9 strings", lambda t: ["image", str(_gwy_strings_bomb(t)), "--out", str(t / "o")],
     "string array"),
    ("TIFF strip inflating to 2 GB", lambda t: ["image", str(_tiff_bomb(t)), "--out", str(t / "o")], "bomb"),
    ("PNG data inflating to 2 GB", lambda t: ["image", str(_png_bomb(t)), "--out", str(t / "o")], "bomb"),
    ("zipped mask inflating to 3.5 GB", lambda t: ["reconstruct", str(_mask_bomb(t)), "--out", str(t / "r.npy")],
     "budget"),
    ("--line-rate 1e-4Hz", lambda t: ["image", str(_good(t)), "--line-rate", "1e-4Hz", "--out", str(t / "o")],
     "budget"),
    ("step --horizon 10000", lambda t: ["step", "--horizon", "10000"], "--horizon 10000"),
    ("identify --delay 100000000", lambda t: ["identify", str(_frf(t, "f.json", {
        "freqs_Hz": [1.0, 2.0, 3.0], "G_uz2stage": {"re": [1.0, 1.0, 1.0], "im": [0.0, 0.0, 0.0]}})),
        "--delay", "100000000"], "--delay 100000000"),
    ("fgm-study --iterations 1e9", lambda t: ["fgm-study", "--iterations", "1000000000"], "--iterations"),
    ("tune --horizons 10000", lambda t: ["tune", "--horizons", "10000", "--scheduler", "synchronous"],
     "--horizon 10000"),
    ("request over --max-memory", lambda t: ["--max-memory", "1MiB", "step", "--duration", "1s"], "1 MiB"),
    ("request over --max-time", lambda t: ["--max-time", "1s", "step", "--duration", "10s"], "time budget of 1 s"),
    # ---- issue 15: unclear or silently accepted ----
    ("FRF lists of 50 and 49 values", lambda t: ["identify", str(_frf(t, "f.json", {
        "freqs_Hz": list(range(1, 51)), "G_uz2stage": {"re": [1.0] * 49, "im": [0.0] * 49}}))], "50 values"),
    ("FRF CSV with 'abc'", lambda t: ["identify", str(_csv(t, "f.csv", "freq_Hz,re,im\n1,abc,0\n2,1,0\n"))],
     "line 2: re = 'abc'"),
    ("samples CSV not UTF-8", lambda t: ["reconstruct", str(_write(t, "s.csv", b"row,col,height\n" + b"1,2,3e-9\n" * 300
                                                                  + b"1,2,\xff\n")),
                                       "--shape", "8x8", "--out", str(t / "r.npy")], "line 302"),
    ("--seed -1", lambda t: ["plan", "--seed", "-1"], "--seed"),
    ("--size 1e-12m", lambda t: ["plan", "--size", "1e-12m"], "--size"),
    ("--shape 2x2", lambda t: ["image", str(_good(t)), "--shape", "2x2", "--out", str(t / "o")], "--shape"),
    ("--line-rate 1e6Hz", lambda t: ["plan", "--line-rate", "1e6Hz"], "--line-rate"),
    ("--noise -1nm", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col,height\n1,2,1e-9\n2,3,2e-9\n3,3,1e-9\n")),
                                "--shape", "8x8", "--noise", "-1nm", "--out", str(t / "r.npy")], "--noise"),
    ("unknown format without Gwyddion or with it", lambda t: ["info", str(_write(t, "x.qqq", b"nothing here"))],
     "x.qqq"),
    # ---- the second hostile pass (inputs other than the issue's) ----
    (".gsf with XRes = 1e9", lambda t: ["image", str(_gsf_file(t, "big.gsf", b"XRes = 1000000000\nYRes = 2\n")),
                                        "--out", str(t / "o")], "1000000000 pixels"),
    (".gsf with XReal = nan", lambda t: ["image", str(_gsf_file(t, "nan.gsf", b"XRes = 2\nYRes = 2\nXReal = nan\n"
                                                                b"YReal = 1e-6\n", np.arange(4, dtype="<f4").tobytes())),
                                         "--out", str(t / "o")], "nan"),
    (".npy of 0 x 5", lambda t: ["image", str(_npy(t, "e.npy", np.zeros((0, 5)))), "--out", str(t / "o")], "0 x 5"),
    ("samples at NaN positions", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col,height\nnan,1,1e-9\n1,1,1e-9\n"
                                                                        "2,2,1e-9\n")), "--shape", "8x8",
                                            "--out", str(t / "r.npy")], "line 2: row and col must be finite"),
    ("samples 1e300 pixels away", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col,height\n1e300,1,1e-9\n"
                                                                         "1,1,1e-9\n2,2,1e-9\n")), "--shape", "8x8",
                                             "--out", str(t / "r.npy")], "outside"),
    ("NPZ values that are text", lambda t: ["reconstruct", str(_npz(t, "v.npz", mask=np.eye(4, dtype=bool),
                                                                   values=np.array(list("abcd")))),
                                            "--out", str(t / "r.npy")], "not heights"),
    ("FRF frequencies as text", lambda t: ["identify", str(_frf(t, "f.json", {"freqs_Hz": ["1", "2"], "G_uz2stage": {
        "re": [1, 1], "im": [0, 0]}}))], "list of numbers"),
    ("FRF with Ts = -1", lambda t: ["identify", str(_frf(t, "f.json", {"freqs_Hz": [1, 2, 3, 4], "Ts": -1,
                                                                       "G_uz2stage": {"re": [1] * 4, "im": [0] * 4}}))],
     "'Ts'"),
    ("--ts 0s", lambda t: ["identify", "--simulate", "--ts", "0s"], "--ts"),
    ("--order 100000", lambda t: ["identify", "--simulate", "--order", "100000"], "--order 100000"),
    ("biharmonic on 4096 x 4096", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col,height\n1,1,1e-9\n2,2,2e-9\n"
                                                                          "3,1,1e-9\n")), "--shape", "4096x4096",
                                             "--method", "biharmonic", "--out", str(t / "r.npy")], "budget"),
    ("FRF file that is a pipe", lambda t: ["identify", str(_fifo(t, "f.json"))], "not a regular file"),
    ("--out a pipe, with --force", lambda t: ["convert", str(_good(t)), "--out", str(_fifo(t, "p.npy")), "--force"],
     "not a regular file"),
    ("specimen that is a pipe", lambda t: ["info", str(_fifo(t, "p.gwy"))], "not a regular file"),
    ("file name of 300 characters", lambda t: ["convert", str(_good(t)), "--out", str(t / ("x" * 300 + ".npy"))],
     "too long"),
    ("--max-time 0.001s", lambda t: ["--max-time", "0.001s", "image", str(_good(t)), "--out", str(t / "o")],
     "time budget"),
    ("--samples into a missing folder", lambda t: ["scan", "--specimen", str(_good(t)), "--shape", "32x32",
                                                   "--samples", str(t / "no" / "s.csv")], "does not exist"),
    ("--out ''", lambda t: ["image", str(_good(t)), "--out", ""], "empty"),
    # ---- issue 25: lists and paths taken for the defaults, --force beyond afmscan's own output ----
    ("tune --horizons ''", lambda t: ["tune", "--horizons", "", "--scheduler", "synchronous"], "--horizons is empty"),
    ("tune --weights ''", lambda t: ["tune", "--weights", "", "--scheduler", "synchronous"], "--weights is empty"),
    ("compare --fractions ''", lambda t: ["compare", str(_good(t)), "--fractions", "", "--out", str(t / "o")],
     "--fractions is empty"),
    ("compare --patterns ''", lambda t: ["compare", str(_good(t)), "--patterns", "", "--out", str(t / "o")],
     "--patterns is empty"),
    ("compare --line-rates 1Hz,,2Hz", lambda t: ["compare", str(_good(t)), "--line-rates", "1Hz,,2Hz", "--out",
                                                 str(t / "o")], "empty item"),
    ("step --sweep 1um,,2um", lambda t: ["step", "--sweep", "1um,,2um"], "empty item"),
    ("export --out ''", lambda t: ["export", "--out", "", "--force"], "empty path"),
    ("compare --out ''", lambda t: ["compare", str(_good(t)), "--out", "", "--force"], "empty path"),
    ("tune --out ''", lambda t: ["tune", "--out", "", "--force"], "empty path"),
    ("sample --out ''", lambda t: ["sample", "--out", ""], "empty path"),
    ("missing file, --out in missing folders", lambda t: ["image", str(t / "nope.png"), "--out",
                                                          str(t / "a" / "b" / "c")], "no such file"),
    ("--out a folder afmscan did not write, with --force", lambda t: (t / "u").mkdir() or (t / "u" / "mine.txt").touch()
     or ["image", str(_good(t)), "--out", str(t / "u"), "--force"], "not written by afmscan"),
    ("--out the folder of the input, with --force", lambda t: (t / "d").mkdir() or
     ["image", str(_npy(t / "d", "in.npy", np.load(_good(t)))), "--out", str(t / "d"), "--force"], "input of this run"),
    ("--rrd the input, with --force", lambda t: ["image", str(_good(t)), "--rrd", str(t / "good.npy"), "--force",
                                                 "--out", str(t / "o")], "input of this run"),
    ("--out of 256 characters", lambda t: ["image", str(_good(t)), "--out", str(t / ("o" * 256))], "too long"),
    # ---- issue 25: clusters and servers ----
    ("tune --workers 1000", lambda t: ["tune", "--workers", "1000"], "--workers 1000"),
    ("compare --scheduler bogus://x", lambda t: ["compare", str(_good(t)), "--out", str(t / "o"), "--scheduler",
                                                 "bogus://x"], "unknown protocol"),
    ("compare --scheduler tcp://[::1", lambda t: ["compare", str(_good(t)), "--out", str(t / "o"), "--scheduler",
                                                  "tcp://[::1"], "--scheduler"),
    ("view --port 99999", lambda t: ["view", str(t), "--port", "99999"], "'--port'"),
    ("image --view-port 99999", lambda t: ["image", str(_good(t)), "--out", str(t / "o"), "--view", "--view-port",
                                           "99999"], "'--view-port'"),
]


def _run(tmp_path, build):
    """Run a case from inside ``tmp_path``: a regression that writes into (or replaces) the current
    folder must hit the case's own folder, never the one the tests run in."""
    import os

    args = build(tmp_path)
    before = {p.name for p in tmp_path.iterdir()}
    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        r = CliRunner().invoke(main, args + (["--no-progress"] if args[0] == "image" else []))
    finally:
        os.chdir(here)
    return r, before


@pytest.mark.parametrize("what,build,word", CASES, ids=[c[0] for c in CASES])
def test_bad_input_one_line_exit_2(tmp_path, what, build, word):
    r, before = _run(tmp_path, build)
    err = r.stderr.strip().splitlines()
    assert r.exit_code == 2, (what, r.output)
    assert len(err) == 1 and err[0].startswith("afmscan: error: "), (what, r.stderr)
    assert word.lower() in err[0].lower(), (what, err[0])
    assert "Traceback" not in r.output
    after = {p.name for p in tmp_path.iterdir()}
    assert after == before, f"{what}: wrote {after - before}"


# ---- issue 15: cases that need more than one command line ------------------------------------
def _child_peak(code, timeout=120):
    """Run ``code`` in a fresh Python; return (exit status, stdout, peak resident MiB, seconds)."""
    import os
    import subprocess
    import time

    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    try:
        out, _ = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        raise
    _, status, ru = os.wait4(p.pid, 0) if p.returncode is None else (p.pid, p.returncode, None)
    peak = (ru.ru_maxrss if ru else 0) / 1024
    return p.returncode, out.decode(errors="replace"), peak, time.perf_counter() - t0


_READ = """
import sys, time
from afmscan.io import read_specimen
from afmscan.io.samples import read_samples
t = time.perf_counter()
try:
    r = read_samples(sys.argv[1]) if sys.argv[1].endswith('.npz') else read_specimen(sys.argv[1])
    print('read', getattr(r, 'shape', None))
except ValueError as e:
    print('refused', type(e).__name__, e)
print('seconds', time.perf_counter() - t)
# VmHWM is this process image's own peak: ru_maxrss would carry over the forking parent's (Linux keeps
# the larger across exec), so a big test runner made every child look big
print('peak_mib', [int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmHWM')][0] / 1024)
"""


@pytest.mark.parametrize("build,expect", [
    (_nid_groupcount, "read (4, 4)"), (_gwy_strings_bomb, "string array"), (_gwy_many, "no image data field"),
    (_png_bomb, "decompression bomb"), (_tiff_bomb, "decompression bomb"), (_mask_bomb, "budget"),
], ids=["nid GroupCount 1e9", "33-byte gwy", "4 MB gwy of 320k components", "PNG bomb", "TIFF bomb",
        "zipped mask bomb"])
def test_hostile_files_are_read_fast_in_little_memory(tmp_path, build, expect):
    f = build(tmp_path)
    rc, out, _, _ = _child_peak(_READ.replace("sys.argv[1]", repr(str(f))))
    assert rc == 0, out
    assert expect in out, out
    seconds = float(out.split("seconds")[1].split()[0])
    peak = float(out.split("peak_mib")[1].split()[0])
    assert seconds < 30, (f.name, seconds)          # was > 120 s (nid, 4 MB gwy) before issue 15
    assert peak < 600, (f.name, peak)              # MiB, imports included (~300); was 3.5-5 GB


def _victim(tmp):
    v = tmp / "victim.txt"
    v.write_text("precious")
    return v


# command, the output it writes, options to keep it short
_WRITERS = [
    (["model", "--save", "{o}"], "m.npz"),
    (["model", "--plot", "{o}"], "m.png"),
    (["step", "--duration", "5ms", "--plot", "{o}"], "s.png"),
    (["step", "--duration", "5ms", "--save-qp", "{o}"], "q.npz"),
    (["identify", "--simulate", "--save-frf", "{o}"], "f.json"),
    (["scan", "--specimen", "{good}", "--shape", "32x32", "--size", "1um", "--samples", "{o}", "--no-progress"],
     "s.csv"),
    (["image", "{good}", "--out", "{o}.dir", "--no-progress", "--no-raster", "--rrd", "{o}"], "run.rrd"),
]


@pytest.mark.parametrize("args,name", _WRITERS, ids=[a[0] + " " + a[-1 if a[-1] != "--no-progress" else -2]
                                                     for a, _ in _WRITERS])
def test_links_at_old_temporary_names_are_not_followed(tmp_path, args, name):
    v = _victim(tmp_path)
    for tmpname in (f"{name}.part", f".{name}.part", f"{name}.part.png", f"{name}.tmp"):
        (tmp_path / tmpname).symlink_to(v)
    o = tmp_path / name
    r = CliRunner().invoke(main, [a.format(o=o, good=_good(tmp_path)) for a in args])
    assert r.exit_code == 0, r.output
    assert v.read_text() == "precious"
    assert o.is_file() and not o.is_symlink() and o.stat().st_size > 0
    # the output itself a link to the victim: refused without --force; with it the link is replaced
    o.unlink()
    o.symlink_to(v)
    r = CliRunner().invoke(main, [a.format(o=o, good=_good(tmp_path)) for a in args])
    assert r.exit_code == 2 and "--force" in r.stderr
    assert v.read_text() == "precious"


def test_links_in_a_tune_out_folder_are_not_followed(tmp_path):
    v = _victim(tmp_path)
    out = tmp_path / "tune"
    out.mkdir()
    for ext in ("md", "csv", "json"):
        for tmpname in (f"tune-output.{ext}.part", f".tune-output.{ext}.part", f"tune-output.{ext}.tmp"):
            (out / tmpname).symlink_to(v)
    r = CliRunner().invoke(main, ["tune", "--weighting", "output", "--horizons", "12", "--weights", "1", "--duration",
                                  "5ms", "--scheduler", "synchronous", "--no-cache", "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert v.read_text() == "precious"
    assert all((out / f"tune-output.{ext}").is_file() for ext in ("md", "csv", "json"))


@pytest.mark.parametrize("args", [
    ["model", "--save", "{t}/m.npz"],
    ["step", "--duration", "5ms", "--plot", "{t}/s.png"],
    ["tune", "--horizons", "12", "--weights", "1", "--duration", "5ms", "--scheduler", "synchronous",
     "--no-cache", "--quiet", "--out", "{t}/tune"],
], ids=["model --save", "step --plot", "tune --out"])
def test_outputs_are_not_overwritten_without_force(tmp_path, args):
    argv = [a.format(t=tmp_path) for a in args]
    r = CliRunner().invoke(main, argv)
    assert r.exit_code == 0, r.output
    written = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    r = CliRunner().invoke(main, argv)
    assert r.exit_code == 2 and "--force" in r.stderr, r.output
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == written
    r = CliRunner().invoke(main, argv + ["--force"])
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize("when", ["during the simulation", "while writing"])
def test_second_image_run_on_one_out_is_refused_and_the_first_kept(tmp_path, monkeypatch, when):
    import afmscan.imaging.job as job
    import afmscan.io.samples as samples

    out = tmp_path / "o"

    def first_run_finishes():
        out.mkdir()
        (out / "report.json").write_text("the first run's")
    if when == "during the simulation":
        real = job.image_specimen

        def patched(*a, **k):
            run = real(*a, **k)
            first_run_finishes()
            return run
        monkeypatch.setattr(job, "image_specimen", patched)
        word = "exists"
    else:
        real = samples.write_samples_xyz

        def patched(*a, **k):
            first_run_finishes()
            return real(*a, **k)
        monkeypatch.setattr(samples, "write_samples_xyz", patched)
        word = "appeared while the run was writing"
    r = CliRunner().invoke(main, ["image", str(_good(tmp_path)), "--out", str(out), "--no-progress", "--no-raster"])
    assert r.exit_code == 2 and word in r.stderr, r.output
    assert (out / "report.json").read_text() == "the first run's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.npy", "o"]


def test_rrd_into_a_missing_folder_is_refused_before_the_run(tmp_path):
    import time

    t0 = time.perf_counter()
    r = CliRunner().invoke(main, ["image", str(_good(tmp_path)), "--out", str(tmp_path / "o"),
                                  "--rrd", str(tmp_path / "no" / "run.rrd"), "--no-progress"])
    assert r.exit_code == 2 and "does not exist" in r.stderr
    assert not (tmp_path / "o").exists()
    assert time.perf_counter() - t0 < 5           # no simulation ran


def test_force_over_a_symlinked_folder_leaves_no_old_folder(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (real / "keep.txt").write_text("target kept")
    (tmp_path / "o").symlink_to(real)
    r = CliRunner().invoke(main, ["image", str(_good(tmp_path)), "--out", str(tmp_path / "o"), "--force",
                                  "--no-progress", "--no-raster", "--no-rrd"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "o").is_dir() and not (tmp_path / "o").is_symlink()
    assert (real / "keep.txt").read_text() == "target kept"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.npy", "o", "real"]


def _catches_sigterm(pid):
    """Whether process ``pid`` has a handler for SIGTERM (``SigCgt`` of /proc/PID/status)."""
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> 14 & 1)
    except OSError:
        pass
    return False


def test_sigterm_stops_the_run_and_leaves_nothing(tmp_path):
    import os
    import signal
    import subprocess
    import time

    good = _good(tmp_path)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "MPLBACKEND": "Agg"}
    for when in ("simulating", "writing"):
        out = tmp_path / f"o-{when}"
        p = subprocess.Popen([sys.executable, "-c", "from afmscan.cli import main; main()", "image", str(good),
                              "--shape", "256x256", "--out", str(out), "--no-progress"],
                             stderr=subprocess.PIPE, env=env)
        t0 = time.perf_counter()
        caught = None
        while p.poll() is None and time.perf_counter() - t0 < 120:
            if caught is None and _catches_sigterm(p.pid):
                caught = time.perf_counter()            # the CLI's handler is in place: the run has begun
            temps = [q for q in tmp_path.iterdir() if q.name.startswith(f".o-{when}.")]
            if caught is not None and ((when == "writing" and temps) or
                                       (when == "simulating" and time.perf_counter() - caught > 0.5)):
                break
            time.sleep(0.005)
        assert p.poll() is None, f"the run ended before SIGTERM ({when})"
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
        assert p.returncode == 143, err
        assert b"terminated; no outputs were written" in err
        left = sorted(q.name for q in tmp_path.iterdir() if q.name != "good.npy")
        assert left == [], (when, left)


def _mount_tmpfs(path, options):
    import subprocess

    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.decode().strip() or 'not root'})")
    return path


def _umount(path):
    import subprocess

    subprocess.run(["umount", str(path)], capture_output=True)


def test_read_only_and_full_file_systems_are_refused_up_front(tmp_path):
    ro = _mount_tmpfs(tmp_path / "ro", "ro,size=1m")
    full = _mount_tmpfs(tmp_path / "full", "size=1m")
    try:
        for args, word in ((["model", "--save", str(ro / "m.npz")], "not writable"),
                           (["image", str(_good(tmp_path)), "--out", str(ro / "o"), "--no-progress"], "not writable"),
                           (["tune", "--horizons", "12", "--weights", "1", "--scheduler", "synchronous",
                             "--out", str(ro / "t")], "not writable"),
                           (["image", str(_good(tmp_path)), "--out", str(full / "o"), "--no-progress"], "MiB free")):
            r = CliRunner().invoke(main, args)
            assert r.exit_code == 2 and word in r.stderr, (args, r.output)
            assert len(r.stderr.strip().splitlines()) == 1
        # a disk that fills while writing: one line, no partial file
        z = np.random.default_rng(0).random((512, 512)) * 1e-8
        np.save(tmp_path / "big.npy", z)
        r = CliRunner().invoke(main, ["convert", str(tmp_path / "big.npy"), "--out", str(full / "big.gsf")])
        assert r.exit_code == 2 and "No space left" in r.stderr, r.output
        assert list(full.iterdir()) == []
    finally:
        _umount(ro)
        _umount(full)


def test_stdout_on_a_full_device_is_one_line_exit_2():
    import os
    import subprocess

    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full here")
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-c", "from afmscan.cli import main; main()", "model", "--json"],
                           stdout=full, stderr=subprocess.PIPE, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    err = r.stderr.decode().strip().splitlines()
    assert r.returncode == 2 and len(err) == 1 and "No space left" in err[0], err


def test_a_corrupted_tune_cache_entry_is_recomputed(tmp_path):
    args = ["tune", "--horizons", "12", "--weights", "1", "--duration", "5ms", "--scheduler", "synchronous",
            "--quiet", "--cache", str(tmp_path / "cache"), "--json"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    entries = list((tmp_path / "cache" / "sweeps").glob("*.json"))
    assert len(entries) == 1
    good = entries[0].read_text()
    for damage in (good[: len(good) // 2], "[1, 2, 3]", good.replace('"settled"', '"settl"'), "\xff garbage"):
        entries[0].write_text(damage, encoding="latin1")
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 0, (damage[:40], r.output)
        assert '"computed": 1' in r.output.replace(" ", "").replace('"computed":1', '"computed": 1')


def _table():
    import tempfile

    rows = ["| bad input | command | message (stderr, exit status 2) |", "|---|---|---|"]
    for what, build, _ in CASES:
        with tempfile.TemporaryDirectory() as d:
            t = pathlib.Path(d)
            args = build(t)
            command = " ".join(args[:3]) if args[0].startswith("--max-") else args[0]
        with tempfile.TemporaryDirectory() as d:
            r, _ = _run(pathlib.Path(d), build)
            msg = r.stderr.strip().replace(d + "/", "").replace("|", "\\|")
            rows.append(f"| {what} | `afmscan {command}` | {msg} |")
    return "\n".join(rows)


if __name__ == "__main__":   # the table of docs/errors.md
    sys.stdout.write(_table() + "\n")
