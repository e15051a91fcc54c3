"""afmscan.io readers: round trips, image variants, non-square pixels and every bad input."""

import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from afmscan.io.specimen import MAX_PIXELS, Specimen, save_specimen, specimen_from_array
from afmscan.io.read import read_specimen


def _z(rows=24, cols=32, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(0, 5e-9, (rows, cols)) + np.linspace(0, 20e-9, cols)[None, :]


def _one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg and len(msg) < 300, msg
    return msg


# ------------------------------------------------------------------------------ round trips
def test_npy_round_trip(tmp_path):
    z = _z()
    spec = specimen_from_array(z, 3e-6)
    save_specimen(spec, tmp_path / "a.npy")
    back = read_specimen(tmp_path / "a.npy", size_m=3e-6)
    np.testing.assert_array_equal(back.z_m, z)
    assert back.x_size_m == pytest.approx(3e-6) and back.y_size_m == pytest.approx(3e-6 * 24 / 32)
    assert back.pixel_size_m == pytest.approx((3e-6 / 32, 3e-6 / 32))


def test_npy_default_size_and_pair(tmp_path):
    np.save(tmp_path / "a.npy", _z(20, 40))
    s = read_specimen(tmp_path / "a.npy")
    assert (s.x_size_m, s.y_size_m) == pytest.approx((5e-6, 2.5e-6))
    s = read_specimen(tmp_path / "a.npy", size_m=(4e-6, 4e-6))   # non-square pixels
    assert s.pixel_size_m == pytest.approx((4e-6 / 20, 4e-6 / 40))


@pytest.mark.parametrize("ext", [".gwy", ".gsf"])
def test_gwyddion_round_trip_non_square(tmp_path, ext):
    z = _z(16, 40)
    spec = Specimen(z, 8e-6, 2e-6, channel="Topo fwd")
    save_specimen(spec, tmp_path / f"a{ext}")
    back = read_specimen(tmp_path / f"a{ext}", size_m=5e-6)   # the file's size wins
    tol = 0 if ext == ".gwy" else 1e-6
    np.testing.assert_allclose(back.z_m, z, rtol=tol, atol=tol * 1e-8)
    assert (back.x_size_m, back.y_size_m) == pytest.approx((8e-6, 2e-6))
    assert back.pixel_size_m == pytest.approx((2e-6 / 16, 8e-6 / 40))
    assert back.channel == "Topo fwd"
    assert back.metadata["size_m_ignored"] == 5e-6


def test_png16_round_trip_with_gwyddion_keys(tmp_path):
    z = _z(30, 20)
    save_specimen(Specimen(z, 2e-6, 3e-6), tmp_path / "a.png")
    back = read_specimen(tmp_path / "a.png")
    step = (z.max() - z.min()) / 65535
    np.testing.assert_allclose(back.z_m, z, atol=0.51 * step)
    assert (back.x_size_m, back.y_size_m) == pytest.approx((2e-6, 3e-6))
    assert back.metadata["z_from"] == "Gwy::ZMin/ZMax"


def test_gwy_unit_conversion_and_channel(tmp_path):
    from gwyfile.objects import GwyContainer, GwyDataField

    z_nm = _z() * 1e9
    c = GwyContainer()
    c["/0/data"] = GwyDataField(np.ones((4, 4)) + np.eye(4), xreal=1.0, yreal=1.0, si_unit_xy="m",
                                si_unit_z="V")
    c["/0/data/title"] = "Phase"
    c["/3/data"] = GwyDataField(z_nm, xreal=2.0, yreal=1.5, si_unit_xy="um", si_unit_z="nm")
    c["/3/data/title"] = "Height"
    c.tofile(str(tmp_path / "a.gwy"))
    s = read_specimen(tmp_path / "a.gwy", channel="height")
    np.testing.assert_allclose(s.z_m, z_nm * 1e-9)
    assert (s.x_size_m, s.y_size_m) == pytest.approx((2e-6, 1.5e-6))
    # the default is the first height channel (a length unit), as for .mi and .nid, not /0/data
    assert read_specimen(tmp_path / "a.gwy").channel == "Height"
    with pytest.raises(ValueError, match="not a length") as e:
        read_specimen(tmp_path / "a.gwy", channel="Phase")         # a field in volts
    _one_line(e)
    with pytest.raises(ValueError, match="no channel 'Amplitude'.*'Phase'.*'Height'") as e:
        read_specimen(tmp_path / "a.gwy", channel="Amplitude")
    _one_line(e)


# ---------------------------------------------------------------------------------- images
def _png_bytes(arr, bit_depth, colour_type, filters=None):
    """Minimal PNG encoder (any filter type per row) for the tests."""
    h, w = arr.shape[:2]
    a = arr.astype(">u2" if bit_depth == 16 else "u1").reshape(h, -1).view(np.uint8).astype(np.int32)
    bpp = (2 if bit_depth == 16 else 1) * (arr.shape[2] if arr.ndim == 3 else 1)
    out = bytearray()
    prev = np.zeros(a.shape[1], np.int32)
    for y in range(h):
        f = 0 if filters is None else filters[y % len(filters)]
        cur = a[y]
        left = np.concatenate([np.zeros(bpp, np.int32), cur[:-bpp]])
        upleft = np.concatenate([np.zeros(bpp, np.int32), prev[:-bpp]])
        if f == 0:
            line = cur
        elif f == 1:
            line = cur - left
        elif f == 2:
            line = cur - prev
        elif f == 3:
            line = cur - (left + prev) // 2
        else:
            pa, pb, pc = np.abs(prev - upleft), np.abs(left - upleft), np.abs(left + prev - 2 * upleft)
            pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, prev, upleft))
            line = cur - pred
        out.append(f)
        out += (line & 0xFF).astype(np.uint8).tobytes()
        prev = cur

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, bit_depth, colour_type, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(bytes(out)))
            + chunk(b"IEND", b""))


def test_png_8bit_grey_full_scale(tmp_path):
    from PIL import Image

    v = np.tile(np.arange(0, 200, 10, dtype=np.uint8), (6, 1))
    Image.fromarray(v).save(tmp_path / "g.png")
    s = read_specimen(tmp_path / "g.png", z_range_m=51e-9, size_m=2e-6)
    np.testing.assert_allclose(s.z_m, v / 255 * 51e-9)     # full scale, not min-max
    assert (s.x_size_m, s.y_size_m) == pytest.approx((2e-6, 2e-6 * 6 / 20))
    s = read_specimen(tmp_path / "g.png")
    assert s.z_m.max() == pytest.approx(190 / 255 * 100e-9)   # documented default 100 nm


def test_png_16bit_grey(tmp_path):
    from PIL import Image

    v = (np.arange(8 * 9).reshape(8, 9) * 900).astype(np.uint16)
    Image.fromarray(v).save(tmp_path / "g16.png")
    s = read_specimen(tmp_path / "g16.png", z_range_m=1e-6)
    np.testing.assert_allclose(s.z_m, v / 65535 * 1e-6)


def test_png_rgb_and_rgba_luminance_rec601(tmp_path):
    from PIL import Image

    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (10, 12, 3), dtype=np.uint8)
    Image.fromarray(rgb).save(tmp_path / "c.png")
    rgba = np.dstack([rgb, np.full((10, 12), 255, np.uint8)])
    Image.fromarray(rgba).save(tmp_path / "c4.png")
    want = (rgb @ np.array([0.299, 0.587, 0.114])) / 255 * 100e-9
    for f in ("c.png", "c4.png"):
        s = read_specimen(tmp_path / f)
        np.testing.assert_allclose(s.z_m, want)
        assert "luminance" in s.metadata["colour"]
    s = read_specimen(tmp_path / "c.png", channel="green")
    np.testing.assert_allclose(s.z_m, rgb[..., 1] / 255 * 100e-9)


@pytest.mark.parametrize("ctype,samples", [(2, 3), (6, 4), (4, 2)])
def test_png_16bit_colour_all_filters(tmp_path, ctype, samples):
    rng = np.random.default_rng(ctype)
    arr = rng.integers(0, 65536, (9, 7, samples)).astype(np.uint16)
    (tmp_path / "c16.png").write_bytes(_png_bytes(arr, 16, ctype, filters=[0, 1, 2, 3, 4]))
    s = read_specimen(tmp_path / "c16.png", z_range_m=1e-6)
    if samples >= 3:
        want = arr[..., :3].astype(float) @ np.array([0.299, 0.587, 0.114])
    else:
        want = arr[..., 0].astype(float)
    np.testing.assert_allclose(s.z_m, want / 65535 * 1e-6)


@pytest.mark.parametrize("dtype,full", [(np.uint8, 255), (np.uint16, 65535)])
def test_tiff_grey_and_rgb(tmp_path, dtype, full):
    import tifffile

    rng = np.random.default_rng(2)
    g = rng.integers(0, full + 1, (12, 10)).astype(dtype)
    tifffile.imwrite(tmp_path / "g.tif", g)
    s = read_specimen(tmp_path / "g.tif", z_range_m=10e-9)
    np.testing.assert_allclose(s.z_m, g / full * 10e-9)
    rgb = rng.integers(0, full + 1, (12, 10, 3)).astype(dtype)
    tifffile.imwrite(tmp_path / "c.tiff", rgb, photometric="rgb")
    s = read_specimen(tmp_path / "c.tiff", z_range_m=10e-9)
    np.testing.assert_allclose(s.z_m, rgb @ np.array([0.299, 0.587, 0.114]) / full * 10e-9)


def test_tiff_float_min_max(tmp_path):
    import tifffile

    f = _z().astype(np.float32)
    tifffile.imwrite(tmp_path / "f.tif", f)
    s = read_specimen(tmp_path / "f.tif", z_range_m=50e-9)
    assert s.z_m.min() == pytest.approx(0) and s.z_m.max() == pytest.approx(50e-9)


# ----------------------------------------------------------------- synthetic .nid and .mi
def nid_bytes(points=16, lines=8, xr=5e-6, yr=5e-6, bits=16, signed=True, blocks=None, seed=0):
    """A small Nanosurf .nid file: forward/backward x Topography/Amplitude."""
    rng = np.random.default_rng(seed)
    names = [("Scan forward", "Topography", "m", 2e-6, -1e-6), ("Scan forward", "Amplitude", "V", 20, -10),
             ("Scan backward", "Topography", "m", 2e-6, -1e-6), ("Scan backward", "Amplitude", "V", 20, -10)]
    lo, hi = (-(2 ** (bits - 1)), 2 ** (bits - 1)) if signed else (0, 2 ** bits)
    dt = np.dtype(f"<{'i' if signed else 'u'}{bits // 8}")
    raws = blocks or [rng.integers(lo, hi, (lines, points)).astype(dt) for _ in names]
    head = ["[DataSet]", "Version=2", "GroupCount=2", "Gr0-Name=Scan forward", "Gr0-ID=0", "Gr0-Count=3",
            "Gr1-Name=Scan backward", "Gr1-ID=0", "Gr1-Count=3",
            "Gr0-Ch1=DataSet-0:1", "Gr0-Ch2=DataSet-0:2", "Gr1-Ch1=DataSet-1:1", "Gr1-Ch2=DataSet-1:2", ""]
    for k, (frame, name, unit, rng_, mn) in enumerate(names):
        head += [f"[DataSet-{k // 2}:{k % 2 + 1}]", "Version=2", f"Points={points}", f"Lines={lines}",
                 f"Frame={frame}", "Dim0Name=X*", "Dim0Unit=m", f"Dim0Range={xr}", "Dim0Min=0",
                 "Dim1Name=Y*", "Dim1Unit=m", f"Dim1Range={yr}", "Dim1Min=0", f"Dim2Name={name}",
                 f"Dim2Unit={unit}", f"Dim2Range={rng_}", f"Dim2Min={mn}", "SaveMode=Binary",
                 f"SaveBits={bits}", f"SaveSign={'Signed' if signed else 'Unsigned'}", "SaveOrder=Intel", ""]
    data = b"".join(r.astype(dt).tobytes() for r in raws)
    return "\r\n".join(head).encode("latin1") + b"#!" + data, raws


def test_nid_non_square_pixels_and_scaling(tmp_path):
    # a real Nanosurf layout: 256 lines x 512 points over a square area
    data, raws = nid_bytes(points=512, lines=256)
    (tmp_path / "a.nid").write_bytes(data)
    s = read_specimen(tmp_path / "a.nid")
    assert s.shape == (256, 512) and s.channel == "Scan forward/Topography"
    assert (s.x_size_m, s.y_size_m) == pytest.approx((5e-6, 5e-6))
    assert s.pixel_size_m == pytest.approx((5e-6 / 256, 5e-6 / 512))
    want = (raws[0].astype(float) + 2 ** 15) / 2 ** 16 * 2e-6 - 1e-6
    np.testing.assert_allclose(s.z_m, np.flipud(want))      # row 0 = top (Gwyddion)
    b = read_specimen(tmp_path / "a.nid", channel="Scan backward/Topography")
    np.testing.assert_allclose(b.z_m, np.flipud((raws[2].astype(float) + 2 ** 15) / 2 ** 16 * 2e-6 - 1e-6))
    with pytest.raises(ValueError, match="'V', not a length") as e:
        read_specimen(tmp_path / "a.nid", channel="Amplitude")
    _one_line(e)
    with pytest.raises(ValueError, match="no channel 'Phase'; channels are 'Scan forward/Topography'") as e:
        read_specimen(tmp_path / "a.nid", channel="Phase")
    _one_line(e)


def test_nid_unsigned_32bit(tmp_path):
    data, raws = nid_bytes(points=8, lines=6, bits=32, signed=False)
    (tmp_path / "a.nid").write_bytes(data)
    s = read_specimen(tmp_path / "a.nid")
    np.testing.assert_allclose(s.z_m, np.flipud(raws[0].astype(float) / 2 ** 32 * 2e-6 - 1e-6))


def mi_bytes(xres=8, yres=6, mode="ASCII", seed=0, length=(15e-6, 15e-6), n_buffers=2):
    rng = np.random.default_rng(seed)
    bufs = [rng.integers(-30000, 30000, (yres, xres)) for _ in range(n_buffers)]
    k = lambda key, val: f"{key:<14}{val}"  # noqa: E731
    head = [k("fileType", "Image"), k("version", "PicoView 0x010002"), k("xPixels", xres), k("yPixels", yres),
            k("xLength", f"{length[0]:e}"), k("yLength", f"{length[1]:e}"), k("scanUp", "TRUE")]
    labels = [("Topography", "um", "1.250000e-001"), ("Deflection", "V", "1.000000e+001")][:n_buffers]
    for lab, unit, rng_ in labels:
        head += [k("bufferLabel", lab), k("trace", "TRUE"), k("bufferUnit", unit), k("bufferRange", rng_),
                 k("colorRed", ""), k("colorHeight", "0.0")]
    head.append(k("data", mode))
    text = ("\n".join(head) + "\n").encode("latin1")
    if mode == "ASCII":
        body = "\n".join(str(int(v)) for b in bufs for v in b.ravel()).encode() + b"\n"
    else:
        body = b"".join(b.astype("<i2").tobytes() for b in bufs)
    return text + body, bufs


@pytest.mark.parametrize("mode", ["ASCII", "BINARY"])
def test_mi_scaling_flip_and_size(tmp_path, mode):
    data, bufs = mi_bytes(xres=10, yres=6, mode=mode, length=(15e-6, 9e-6))
    (tmp_path / "a.mi").write_bytes(data)
    s = read_specimen(tmp_path / "a.mi")
    assert s.channel == "Topography" and s.shape == (6, 10)
    np.testing.assert_allclose(s.z_m, np.flipud(bufs[0]) / 32768 * 0.125e-6)
    assert (s.x_size_m, s.y_size_m) == pytest.approx((15e-6, 9e-6))
    assert s.pixel_size_m == pytest.approx((1.5e-6, 1.5e-6))
    with pytest.raises(ValueError, match="'V', not a length"):
        read_specimen(tmp_path / "a.mi", channel="deflection")


# ---------------------------------------------------------------------------- bad inputs
def test_missing_file_directory_extension_empty(tmp_path):
    with pytest.raises(ValueError, match="no such file") as e:
        read_specimen(tmp_path / "nothere.gwy")
    _one_line(e)
    with pytest.raises(ValueError, match="is a directory"):
        read_specimen(tmp_path)
    (tmp_path / "x.bmp").write_bytes(b"BM....")
    # not a native extension: Gwyddion's converter is asked (formats extra), or the extra is named
    from afmscan.io.read_gwyddion import gwyddion_available

    want = (r"x\.bmp: neither afmscan's readers \(\.png.*\.nid\) nor Gwyddion's" if gwyddion_available()
            else r"x\.bmp: afmscan reads \.png.*\.nid natively.*pip install 'afmscan\[formats\]'")
    with pytest.raises(ValueError, match=want) as e:
        read_specimen(tmp_path / "x.bmp")
    _one_line(e)
    (tmp_path / "e.gsf").write_bytes(b"")
    with pytest.raises(ValueError, match="empty"):
        read_specimen(tmp_path / "e.gsf")


def test_z_range_refused_for_formats_with_units(tmp_path):
    save_specimen(Specimen(_z(), 1e-6, 1e-6), tmp_path / "a.gwy")
    with pytest.raises(ValueError, match="z_range_m applies only to PNG/TIFF"):
        read_specimen(tmp_path / "a.gwy", z_range_m=1e-9)
    with pytest.raises(ValueError, match="size_m"):
        read_specimen(tmp_path / "a.gwy", size_m=-1)


def _gsf(xres, yres, data=None, extra=""):
    head = (f"Gwyddion Simple Field 1.0\nXRes = {xres}\nYRes = {yres}\nXReal = 1e-06\nYReal = 1e-06\n"
            f"XYUnits = m\nZUnits = m\n{extra}").encode()
    head += b"\0" * (4 - len(head) % 4)
    return head + (b"" if data is None else np.asarray(data, "<f4").tobytes())


def _gwy_file(path, z, xres=None, yres=None):
    from gwyfile.objects import GwyContainer, GwyDataField

    c = GwyContainer()
    df = GwyDataField(np.asarray(z, dtype=float), xreal=1e-6, yreal=1e-6, si_unit_xy="m", si_unit_z="m")
    if xres:
        df["xres"], df["yres"] = xres, yres
    c["/0/data"] = df
    c["/0/data/title"] = "Height"
    c.tofile(str(path))


def _png16(path, v):
    from PIL import Image

    Image.fromarray(np.asarray(v, dtype=np.uint16)).save(path)


def _make(kind, case, tmp_path):
    """Write a bad file of format ``kind`` for ``case``; returns its path."""
    ok = _z(8, 8)
    nan = ok.copy()
    nan[2, 3] = np.nan
    inf = ok.copy()
    inf[1, 1] = np.inf
    p = tmp_path / f"bad_{case}.{kind}"
    if kind == "npy":
        arr = {"nan": nan, "inf": inf, "constant": np.full((8, 8), 3e-9), "line": ok[:1]}.get(case)
        if case == "corrupt":
            p.write_bytes(b"\x93NUMPY garbage garbage garbage")
        elif case == "truncated":
            np.save(p, ok)
            p.write_bytes(p.read_bytes()[:-40])
        elif case == "large":
            with open(p, "wb") as fh:  # header only: shape 5000 x 5000 (no data allocated or present)
                np.lib.format.write_array_header_1_0(
                    fh, {"descr": "<f8", "fortran_order": False, "shape": (5000, 5000)})
        else:
            np.save(p, arr)
    elif kind == "gsf":
        if case == "corrupt":
            p.write_bytes(b"Gwyddion Simple Field 1.0\nXRes = many\nYRes = 4\n\0\0\0" + bytes(64))
        elif case == "truncated":
            p.write_bytes(_gsf(8, 8, ok)[:-10])
        elif case == "large":
            p.write_bytes(_gsf(5000, 5000))
        else:
            arr = {"nan": nan, "inf": inf, "constant": np.zeros((8, 8)), "line": ok[:1]}[case]
            p.write_bytes(_gsf(arr.shape[1], arr.shape[0], arr))
    elif kind == "gwy":
        if case == "corrupt":
            p.write_bytes(b"GWYP" + b"GwyContainer\0" + struct.pack("<I", 10 ** 6) + b"\x01\x02junk")
        elif case == "truncated":
            _gwy_file(p, ok)
            p.write_bytes(p.read_bytes()[:-100])
        elif case == "large":
            _gwy_file(p, ok, 5000, 5000)
        else:
            arr = {"nan": nan, "inf": inf, "constant": np.ones((8, 8)) * 1e-9, "line": ok[:1]}[case]
            _gwy_file(p, arr)
    elif kind == "png":
        v = (np.arange(64).reshape(8, 8) * 1000).astype(np.uint16)
        if case == "corrupt":
            p.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0\0\0\rIHDR" + bytes(40))
        elif case == "truncated":
            _png16(p, v)
            p.write_bytes(p.read_bytes()[:-30])
        elif case == "large":
            ihdr = struct.pack(">IIBBBBB", 5000, 5000, 16, 0, 0, 0, 0)
            p.write_bytes(b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + b"IHDR" + ihdr
                          + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr) & 0xFFFFFFFF))
        elif case == "constant":
            _png16(p, np.full((8, 8), 7))
        elif case == "line":
            _png16(p, v[:1])
        else:
            return None  # PNG cannot hold NaN/inf
    elif kind == "tif":
        import tifffile

        v = (np.arange(64).reshape(8, 8) * 1000).astype(np.uint16)
        if case == "corrupt":
            p.write_bytes(b"II*\x00garbage garbage")
        elif case == "truncated":
            tifffile.imwrite(p, v)
            p.write_bytes(p.read_bytes()[:-60])
        elif case == "large":
            tifffile.imwrite(p, v)
            with tifffile.TiffFile(p, mode="r+b") as tf:
                tf.pages[0].tags["ImageWidth"].overwrite(5000)
                tf.pages[0].tags["ImageLength"].overwrite(5000)
        elif case == "constant":
            tifffile.imwrite(p, np.full((8, 8), 9, np.uint16))
        elif case == "line":
            tifffile.imwrite(p, v[:1])
        else:
            tifffile.imwrite(p, np.where(np.eye(8) > 0, np.nan if case == "nan" else np.inf, 1.0)
                             .astype(np.float32))
    elif kind == "nid":
        if case == "corrupt":
            p.write_bytes(b"[DataSet]\r\nGroupCount=two\r\n#!" + bytes(100))
        elif case == "truncated":
            p.write_bytes(nid_bytes()[0][:-50])
        elif case == "large":
            p.write_bytes(nid_bytes()[0].replace(b"Points=16", b"Points=5000").replace(b"Lines=8", b"Lines=5000"))
        elif case == "constant":
            p.write_bytes(nid_bytes(blocks=[np.zeros((8, 16), "<i2")] * 4)[0])
        elif case == "line":
            p.write_bytes(nid_bytes(points=16, lines=1)[0])
        else:
            return None
    elif kind == "mi":
        if case == "corrupt":
            data = mi_bytes()[0]
            p.write_bytes(data.replace(b"\n-", b"\nx-", 3).replace(b"\n1", b"\nQ", 3))
        elif case == "truncated":
            p.write_bytes(mi_bytes(mode="BINARY")[0][:-20])
        elif case == "large":
            p.write_bytes(mi_bytes()[0].replace(b"xPixels       8", b"xPixels       5000")
                          .replace(b"yPixels       6", b"yPixels       5000"))
        elif case == "constant":
            data, bufs = mi_bytes(mode="BINARY", n_buffers=1)
            head = data[:len(data) - 2 * bufs[0].size]
            p.write_bytes(head + np.full(bufs[0].size, 5, "<i2").tobytes())
        elif case == "line":
            p.write_bytes(mi_bytes(xres=8, yres=1)[0])
        else:
            return None
    return p


_EXPECT = {"nan": "NaN", "inf": "infinite", "constant": "constant", "line": "at least 2 rows",
           "large": "above the limit", "corrupt": "corrupt|not a|malformed|not a number|not a valid",
           "truncated": "truncated|corrupt"}


@pytest.mark.parametrize("kind", ["npy", "gsf", "gwy", "png", "tif", "nid", "mi"])
@pytest.mark.parametrize("case", list(_EXPECT))
def test_bad_inputs_give_one_line_value_error(tmp_path, kind, case):
    p = _make(kind, case, tmp_path)
    if p is None:
        pytest.skip(f"{kind} cannot hold {case} values")
    with pytest.raises(ValueError, match=_EXPECT[case]) as e:
        read_specimen(p)
    msg = _one_line(e)
    assert p.name in msg or case in ("line", "constant", "nan", "inf")


def test_large_refused_before_allocating(tmp_path, monkeypatch):
    """The size check runs on the header: the data readers are never reached."""
    def boom(*a, **k):
        raise AssertionError("data read before the size check")

    monkeypatch.setattr(np, "fromfile", boom)
    for kind in ("gsf", "nid", "mi", "npy", "png", "tif"):
        p = _make(kind, "large", tmp_path)
        with pytest.raises(ValueError, match=f"5000 x 5000 pixels .* above the limit of {MAX_PIXELS / 1e6:.1f} Mpx"):
            read_specimen(p)


# -------------------------------------------------------------------------------- properties
@settings(max_examples=25, deadline=None)
@given(rows=st.integers(2, 40), cols=st.integers(2, 40), w=st.floats(1e-8, 1e-4), h=st.floats(1e-8, 1e-4),
       ext=st.sampled_from([".gsf", ".gwy", ".png"]), seed=st.integers(0, 2 ** 16))
def test_round_trip_property(tmp_path_factory, rows, cols, w, h, ext, seed):
    z = np.random.default_rng(seed).normal(0, 1e-8, (rows, cols))
    z[0, 0] += 1e-9   # never constant
    path = tmp_path_factory.mktemp("rt") / f"s{ext}"
    save_specimen(Specimen(z, w, h), path)
    back = read_specimen(path)
    assert back.shape == (rows, cols)
    assert (back.x_size_m, back.y_size_m) == pytest.approx((w, h), rel=1e-12)
    tol = {".gwy": 0.0, ".gsf": 1e-7 * np.abs(z).max(), ".png": 0.51 * np.ptp(z) / 65535}[ext]
    np.testing.assert_allclose(back.z_m, z, rtol=0, atol=tol + 1e-30)
