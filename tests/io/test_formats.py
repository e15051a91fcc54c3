"""Every format through one reader: native readers against Gwyddion's own, and the formats only
Gwyddion reads (through gwyddionpy, the ``formats`` extra), on small files written here.

Files written by hand from the formats' layouts: Agilent ``.mi`` in ASCII, BINARY and BINARY_32,
WSxM ``.stp``/``.top``, SPIP ``.asc``, Surfstand ``.sdf``, Gwyddion's ASCII matrix ``.txt``,
NRRD; the real Nanosurf ``.nid`` and Agilent ``.mi`` of ../shared/data. What Gwyddion reads is
the reference: afmscan must give the same heights, sizes and channel names.
"""

import numpy as np
import pytest

from afmscan.io import read_specimen, save_specimen, specimen_from_array
from afmscan.io.read_gwyddion import gwyddion_available

needs_gwyddion = pytest.mark.skipif(
    not gwyddion_available(),
    reason="gwyddionpy and its converter are not installed (the formats extra: pip install 'afmscan[formats]')")

Z = (np.arange(12, dtype=float).reshape(3, 4) ** 1.5 + 1.0) * 1e-9     # 3 x 4 px, metres, not symmetric


def _gwy(path):
    import gwyddionpy

    return gwyddionpy.load(path)


def _mi_bytes(z_counts, mode, xres, yres, extra_buffers=()):
    """A PicoView .mi of one Topography buffer (um, range 0.125) and ``extra_buffers`` (V), bottom line first."""
    lines = ["fileType      Image", f"xPixels       {xres}", f"yPixels       {yres}", "xLength       2.000000e-006",
             "yLength       1.500000e-006", "scanUp        TRUE"]
    bufs = [("Topography", "um", "1.250000e-001")] + [(b, "V", "1.000000e+001") for b in extra_buffers]
    for label, unit, rng in bufs:
        lines += [f"bufferLabel   {label}", "trace         TRUE", f"bufferUnit    {unit}", f"bufferRange   {rng}"]
    data = np.concatenate([np.asarray(z_counts)[::-1].ravel()] * len(bufs))
    head = ("\n".join(lines) + "\n").encode()
    if mode == "ASCII":
        return head + b"data          ASCII\n" + ("\n".join(str(int(v)) for v in data) + "\n").encode()
    if mode == "BINARY":
        return head + b"data          BINARY\n" + data.astype("<i2").tobytes()
    return head + b"data          BINARY_32\n" + (data.astype(np.int64) * 65536).astype("<i4").tobytes()


@pytest.mark.parametrize("mode", ["ASCII", "BINARY", "BINARY_32"])
def test_mi_every_data_mode_reads_the_same_heights(tmp_path, mode):
    counts = np.arange(-6, 6).reshape(3, 4) * 2500          # int16 counts, row 0 = top
    p = tmp_path / f"{mode}.mi"
    p.write_bytes(_mi_bytes(counts, mode, 4, 3, ("Sum",)))
    s = read_specimen(p)
    np.testing.assert_allclose(s.z_m, counts / 32768 * 0.125e-6, rtol=1e-12)
    assert (s.x_size_m, s.y_size_m) == (2e-6, 1.5e-6) and s.channel == "Topography"
    assert s.metadata["data_mode"] == mode.lower()


def test_mi_without_a_physical_size_reads_with_the_callers_size(tmp_path):
    """A PicoView .mi whose header has no xLength/yLength (seen on a real BINARY_32 export): the
    heights read as always; the size is --size's, else the default width, and says so."""
    counts = np.arange(-6, 6).reshape(3, 4) * 2500
    raw = _mi_bytes(counts, "BINARY_32", 4, 3).replace(b"xLength       2.000000e-006\n", b"")
    p = tmp_path / "nosize.mi"
    p.write_bytes(raw.replace(b"yLength       1.500000e-006\n", b""))
    s = read_specimen(p, size_m=8e-6)
    np.testing.assert_allclose(s.z_m, counts / 32768 * 0.125e-6, rtol=1e-12)
    assert (s.x_size_m, s.y_size_m) == (8e-6, 6e-6) and s.metadata["size_from"] == "argument"
    assert read_specimen(p).metadata["size_from"] == "default"


@needs_gwyddion
@pytest.mark.parametrize("mode", ["BINARY", "BINARY_32"])
def test_mi_binary_modes_equal_gwyddion(tmp_path, mode):
    counts = np.arange(-6, 6).reshape(3, 4) * 2500
    p = tmp_path / f"{mode}.mi"
    p.write_bytes(_mi_bytes(counts, mode, 4, 3, ("Sum",)))
    g = _gwy(p).channels["Topography"]
    s = read_specimen(p)
    np.testing.assert_allclose(s.z_m, g.data, rtol=1e-12, atol=0)
    assert (s.x_size_m, s.y_size_m) == (g.xreal, g.yreal)


@needs_gwyddion
def test_mi_ascii_scale_of_the_bundled_converter_differs_by_a_constant(tmp_path):
    """Gwyddion's converter (gwyddionpy-converter 0.1) scales ASCII .mi 1.379 times larger than its
    own BINARY reading of the same counts; afmscan keeps one scale (BINARY's, Magni's, Gwyddion
    2.61's source) for all modes. Measured here so that a converter update that changes it shows."""
    counts = np.arange(-6, 6).reshape(3, 4) * 2500 + 1250          # no zero count
    p = tmp_path / "a.mi"
    p.write_bytes(_mi_bytes(counts, "ASCII", 4, 3))
    ratio = _gwy(p).channels["Topography"].data / read_specimen(p).z_m
    assert np.allclose(ratio, ratio.flat[0]) and 1.37 < ratio.flat[0] < 1.39


def test_real_mi_ascii_file(shared_data):
    s = read_specimen(shared_data / "afm/braker/may12_WORKS.mi")
    assert s.shape == (256, 256) and s.metadata["data_mode"] == "ascii"
    assert s.z_m.min() == pytest.approx(-125e-9 * 32767 / 32768)     # the clipped hole bottoms: full scale


@needs_gwyddion
def test_real_nid_native_reader_equals_gwyddion(shared_data):
    for name in ("circles", "squares_holes"):
        p = shared_data / f"afm/nid/{name}.nid"
        g = _gwy(p)
        for native, gname in (("Scan forward/Topography", "Topography forward"),
                              ("Scan backward/Topography", "Topography backward")):
            s = read_specimen(p, channel=native)
            c = g.channels[gname]
            np.testing.assert_array_equal(s.z_m, c.data)
            assert (s.x_size_m, s.y_size_m) == (c.xreal, c.yreal)


@needs_gwyddion
def test_real_mi_binary_32_of_the_real_file_equals_gwyddion(shared_data, tmp_path):
    """The shared ASCII file rewritten as BINARY_32 (the mode of Magni's example that failed)."""
    raw = (shared_data / "afm/braker/may12_WORKS.mi").read_bytes()
    i = raw.index(b"data          ASCII")
    counts = np.array(raw[i:].split(b"\n", 1)[1].split()).astype(np.int64)
    p = tmp_path / "b32.mi"
    p.write_bytes(raw[:i] + b"data          BINARY_32\n" + (counts * 65536).astype("<i4").tobytes())
    s = read_specimen(p)
    np.testing.assert_array_equal(s.z_m, _gwy(p).channels["Topography"].data)
    np.testing.assert_allclose(s.z_m, read_specimen(shared_data / "afm/braker/may12_WORKS.mi").z_m, rtol=1e-12)


# ---- formats only Gwyddion reads ---------------------------------------------------------------
def _wsxm(z):
    zn = z / 1e-9
    body = ("\r\n[Control]\r\n\r\n    X Amplitude: 4 \xb5m\r\n    Y Amplitude: 3 \xb5m\r\n\r\n[General Info]\r\n\r\n"
            "    Image Data Type: double\r\n    Number of columns: 4\r\n    Number of rows: 3\r\n"
            f"    Z Amplitude: {np.ptp(zn):g} nm\r\n\r\n[Header end]\r\n")
    head = "WSxM file copyright Nanotec Electronica\r\nSxM Image file\r\nImage header size: {:05d}\r\n"
    n = len((head.format(0) + body).encode("latin1"))
    # Gwyddion shows WSxM data rotated by 180 degrees from the stored order
    return (head.format(n) + body).encode("latin1") + zn[::-1, ::-1].astype("<f8").tobytes()


def _spip(z):
    return ("# File Format = ASCII\n# Created by SPIP 4.0\n# x-pixels = 4\n# y-pixels = 3\n# x-length = 4000\n"
            "# y-length = 3000\n# x-offset = 0\n# y-offset = 0\n# z-unit = nm\n# Start of Data:\n"
            + "\n".join("\t".join(f"{v / 1e-9:.9f}" for v in r) for r in z) + "\n").encode()


def _sdf(z):
    head = ("aBCR-1.0\nManufacID = afmscan\nCreateDate = 010120201200\nModDate = 010120201200\nNumPoints = 4\n"
            "NumProfiles = 3\nXscale = 1.0E-06\nYscale = 1.0E-06\nZscale = 1.0E-09\nZresolution = -1\n"
            "Compression = 0\nDataType = 7\nCheckType = 0\nNumDataSet = 1\nNanPresent = 0\n*\n")
    return (head + "\n".join(" ".join(f"{v / 1e-9:.9f}" for v in r) for r in z) + "\n*\n").encode()


def _ascii_matrix(z):
    return ("# Channel: Height\n# Width: 4.000 um\n# Height: 3.000 um\n# Value units: m\n"
            + "\n".join("\t".join(f"{v:.9e}" for v in r) for r in z) + "\n").encode()


def _nrrd(z):
    return (b"NRRD0004\ntype: double\ndimension: 2\nsizes: 4 3\nspacings: 1e-6 1e-6\nunits: \"m\" \"m\"\n"
            b"encoding: raw\nendian: little\n\n" + z.astype("<f8").tobytes())


@needs_gwyddion
@pytest.mark.parametrize("name,make,channel,module", [
    ("scan.stp", _wsxm, "Topography", "wsxmfile"),
    ("scan.top", _wsxm, "Topography", "wsxmfile"),
    ("scan.asc", _spip, "Topography", "spip-asc"),
    ("scan.sdf", _sdf, "Topography", "sdfile-txt"),
    ("scan.txt", _ascii_matrix, "Height", "asciiexport"),
    ("scan.nrrd", _nrrd, "channel 0", "nrrdfile"),          # untitled in the file
])
def test_formats_only_gwyddion_reads(tmp_path, name, make, channel, module):
    p = tmp_path / name
    p.write_bytes(make(Z))
    s = read_specimen(p)
    np.testing.assert_allclose(s.z_m, Z, rtol=1e-8)
    assert (s.x_size_m, s.y_size_m) == pytest.approx((4e-6, 3e-6), rel=1e-9)
    assert s.channel == channel and s.metadata["format"] == f"gwyddion:{module}"
    assert s.source == str(p)


@needs_gwyddion
def test_afmscan_gsf_and_gwy_read_back_by_gwyddion(tmp_path):
    spec = specimen_from_array(Z, 4e-6, 3e-6, channel="Height")
    for ext in (".gsf", ".gwy"):
        save_specimen(spec, tmp_path / f"a{ext}")
        c = next(iter(_gwy(tmp_path / f"a{ext}").channels.values()))
        np.testing.assert_allclose(c.data, Z, rtol=1e-6 if ext == ".gsf" else 0)
        assert (c.xreal, c.yreal, c.si_unit_z, c.si_unit_xy) == (pytest.approx(4e-6), pytest.approx(3e-6), "m", "m")


@needs_gwyddion
def test_gwyddion_errors_are_one_line(tmp_path):
    p = tmp_path / "x.jpk"
    p.write_bytes(b"not a JPK file at all")
    with pytest.raises(ValueError, match=r"x\.jpk: neither afmscan's readers .* nor Gwyddion's") as e:
        read_specimen(p)
    assert "\n" not in str(e.value) and str(tmp_path) not in str(e.value)
    p = tmp_path / "scan.asc"
    p.write_bytes(_spip(Z))
    with pytest.raises(ValueError, match="no channel 'Phase'; channels are 'Topography'"):
        read_specimen(p, channel="Phase")


def test_without_gwyddion_the_message_names_the_extra(tmp_path, monkeypatch):
    import afmscan.io.read_gwyddion as rg

    monkeypatch.setattr(rg, "gwyddion_available", lambda: False)
    p = tmp_path / "scan.jpk"
    p.write_bytes(b"whatever")
    with pytest.raises(ValueError, match=r"for \.jpk .* pip install 'afmscan\[formats\]'") as e:
        read_specimen(p)
    assert "\n" not in str(e.value)


@needs_gwyddion
def test_converter_runs_inside_the_time_budget(tmp_path, monkeypatch):
    monkeypatch.setenv("AFMSCAN_MAX_TIME", "1e-6s")
    p = tmp_path / "scan.asc"
    p.write_bytes(_spip(Z))
    with pytest.raises(ValueError, match="did not finish within"):
        read_specimen(p)


def test_nid_channels_answer_to_gwyddions_names(shared_data):
    """`--channel "Topography backward"` (Gwyddion's title) and afmscan's "Scan backward/Topography" are the
    same channel; every name afmscan gives as Gwyddion's is one Gwyddion itself gives."""
    from afmscan.io.info import describe_file

    path = shared_data / "afm" / "nid" / "circles.nid"
    a = read_specimen(path, channel="Topography backward")
    b = read_specimen(path, channel="Scan backward/Topography")
    assert a.channel == b.channel == "Scan backward/Topography"
    np.testing.assert_array_equal(a.z_m, b.z_m)
    names = [c["gwyddion_name"] for c in describe_file(path)["channels"]]
    assert names == ["Topography forward", "Amplitude forward", "Topography backward", "Amplitude backward"]
    gwyddionpy = pytest.importorskip("gwyddionpy")
    assert set(names) == set(gwyddionpy.load(path).channels)
