"""afmscan info and convert, float TIFF in metres, samples.xyz, PNG decoding by libraries."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.io import read_specimen, save_specimen, specimen_from_array


def _spec():
    yy, xx = np.mgrid[0:24, 0:32]
    return specimen_from_array(1e-9 * np.sin(xx / 3.0) * np.cos(yy / 5.0) + 2e-9 * (xx > 15), 4e-6, 3e-6,
                               channel="Height")


@pytest.mark.parametrize("ext", [".npy", ".gwy", ".gsf", ".tif", ".png"])
def test_convert_writes_heights_as_read(tmp_path, ext):
    src = tmp_path / "a.gwy"
    save_specimen(_spec(), src)
    out = tmp_path / f"b{ext}"
    r = CliRunner().invoke(main, ["convert", str(src), "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["channel"] == "Height" and d["level"] == "none"
    back = read_specimen(out, size_m=4e-6)
    tol = np.ptp(_spec().z_m) / 65535 if ext == ".png" else (1e-7 * 3e-9 if ext in (".gsf", ".tif") else 0)
    np.testing.assert_allclose(back.z_m, _spec().z_m, atol=tol, rtol=0 if ext != ".tif" else 1e-6)
    if ext != ".npy":
        assert (back.x_size_m, back.y_size_m) == pytest.approx((4e-6, 3e-6))
    r = CliRunner().invoke(main, ["convert", str(src), "--out", str(out)])
    assert r.exit_code == 2 and "--force" in r.stderr


def test_convert_levels_only_when_asked(tmp_path):
    src = tmp_path / "a.gsf"
    save_specimen(_spec(), src)
    r = CliRunner().invoke(main, ["convert", str(src), "--out", str(tmp_path / "l.npy"), "--level", "plane"])
    assert r.exit_code == 0, r.output
    z = np.load(tmp_path / "l.npy")
    assert abs(z.mean()) < 1e-15 and np.abs(z - read_specimen(src).z_m).max() > 1e-10


def test_info_lists_channels_with_sizes_and_units(tmp_path):
    from gwyfile.objects import GwyContainer, GwyDataField

    c = GwyContainer()
    c["/0/data"] = GwyDataField(np.ones((4, 4)) + np.eye(4), xreal=1e-6, yreal=1e-6, si_unit_xy="m", si_unit_z="V")
    c["/0/data/title"] = "Phase"
    c["/1/data"] = GwyDataField(np.eye(5, 6) * 1e-9, xreal=6e-6, yreal=5e-6, si_unit_xy="m", si_unit_z="m")
    c["/1/data/title"] = "Topography"
    c.tofile(str(tmp_path / "a.gwy"))
    r = CliRunner().invoke(main, ["info", str(tmp_path / "a.gwy"), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["default_channel"] == "Topography" and d["reader"] == "afmscan"
    by = {ch["name"]: ch for ch in d["channels"]}
    assert by["Phase"]["z_unit"] == "V" and not by["Phase"]["height"]
    assert by["Topography"]["shape"] == [5, 6] and by["Topography"]["size_m"] == [6e-6, 5e-6]
    r = CliRunner().invoke(main, ["info", str(tmp_path / "a.gwy")])
    assert r.exit_code == 0 and "* Topography" in r.output and "6 x 5 um" in r.output


def test_info_of_real_files(shared_data):
    d = __import__("afmscan.io.info", fromlist=["describe_file"]).describe_file(shared_data / "afm/nid/circles.nid")
    assert d["default_channel"] == "Scan forward/Topography" and len(d["channels"]) == 4
    assert d["channels"][0]["size_m"] == pytest.approx([5e-5, 5e-5])


def test_samples_xyz_puts_points_on_their_pixels(tmp_path):
    from afmscan.io.samples import samples_xyz, write_samples_xyz

    s = {"row": np.array([0.0, 2.0, 1.4]), "col": np.array([0.0, 3.0, 0.6]), "height_m": np.array([1e-9, 2e-9, 3e-9])}
    write_samples_xyz(tmp_path / "s.xyz", s, (1e-8, 2e-8))
    xyz = np.loadtxt(tmp_path / "s.xyz", comments="#")
    np.testing.assert_allclose(xyz, samples_xyz(s, (1e-8, 2e-8)))
    np.testing.assert_allclose(xyz[1], [3.5 * 2e-8, 2.5 * 1e-8, 2e-9])     # pixel (2, 3) centre, metres
    # rasterised back: the pixel whose area holds each point
    assert np.array_equal(np.floor(xyz[:, 1] / 1e-8), np.rint(s["row"]))
    assert np.array_equal(np.floor(xyz[:, 0] / 2e-8), np.rint(s["col"]))


def test_image_writes_samples_xyz_matching_samples_csv(tmp_path):
    import csv

    yy, xx = np.mgrid[0:32, 0:32]
    np.save(tmp_path / "g.npy", -20e-9 * (((xx % 8) < 4) & ((yy % 8) < 4)))
    r = CliRunner().invoke(main, ["image", str(tmp_path / "g.npy"), "--out", str(tmp_path / "o"), "--no-progress",
                                  "--no-raster", "--no-rrd"])
    assert r.exit_code == 0, r.output
    xyz = np.loadtxt(tmp_path / "o" / "samples.xyz", comments="#")
    with open(tmp_path / "o" / "samples.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(xyz) > 0
    dx = 5e-6 / 32
    np.testing.assert_allclose(xyz[:, 0], [(float(r["col"]) + 0.5) * dx for r in rows], rtol=1e-8)
    np.testing.assert_allclose(xyz[:, 2], [float(r["height"]) for r in rows], rtol=1e-8)
    assert "samples.xyz" in json.loads((tmp_path / "o" / "report.json").read_text())["outputs"]


def test_16_bit_colour_png_decoded_by_a_library_fast(tmp_path):
    """A 16-bit RGB PNG with Paeth filters: the pure-Python row filter it replaced took > 60 s."""
    import time

    imagecodecs = pytest.importorskip("imagecodecs", reason="16-bit colour PNGs need the formats extra")
    rng = np.random.default_rng(0)
    a = (rng.random((256, 256, 3)) * 65535).astype(np.uint16)
    (tmp_path / "c.png").write_bytes(imagecodecs.png_encode(a))
    t0 = time.perf_counter()
    s = read_specimen(tmp_path / "c.png", channel="green")
    assert time.perf_counter() - t0 < 5
    np.testing.assert_allclose(s.z_m, a[..., 1] / 65535 * 100e-9)


def test_image_channel_option(tmp_path):
    from gwyfile.objects import GwyContainer, GwyDataField

    yy, xx = np.mgrid[0:32, 0:32]
    c = GwyContainer()
    for n, (title, z) in enumerate((("Topography", 1e-8 * ((xx % 8) < 4)), ("Retrace", 1e-8 * ((yy % 8) < 4)))):
        c[f"/{n}/data"] = GwyDataField(z.astype(float), xreal=2e-6, yreal=2e-6, si_unit_xy="m", si_unit_z="m")
        c[f"/{n}/data/title"] = title
    c.tofile(str(tmp_path / "a.gwy"))
    r = CliRunner().invoke(main, ["image", str(tmp_path / "a.gwy"), "--channel", "Retrace", "--out",
                                  str(tmp_path / "o"), "--no-progress", "--no-raster", "--no-rrd", "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output[r.output.index("{"):])["specimen"]["channel"] == "Retrace"
    r = CliRunner().invoke(main, ["image", str(tmp_path / "a.gwy"), "--channel", "Phase", "--out", str(tmp_path / "p")])
    assert r.exit_code == 2 and "no channel 'Phase'" in r.stderr


def test_reconstruct_channel_option(tmp_path):
    rows = "row,col,height,height2\n" + "".join(f"{r},{c},{1e-9 * r},{2e-9 * c}\n" for r in range(8)
                                               for c in range(0, 8, 2))
    (tmp_path / "s.csv").write_text(rows)
    r = CliRunner().invoke(main, ["reconstruct", str(tmp_path / "s.csv"), "--shape", "8x8", "--method", "linear",
                                  "--channel", "height2", "--out", str(tmp_path / "r.npy")])
    assert r.exit_code == 0, r.output
    z = np.load(tmp_path / "r.npy")
    assert np.ptp(z[:, 0]) < 1e-12 and np.ptp(z[0]) > 1e-9          # varies with the column only
    r = CliRunner().invoke(main, ["reconstruct", str(tmp_path / "s.csv"), "--shape", "8x8", "--channel", "nope",
                                  "--out", str(tmp_path / "q.npy")])
    assert r.exit_code == 2 and "missing column(s) nope" in r.stderr


def test_samples_gxyzf_is_what_gwyddion_detects_and_loads(tmp_path):
    """samples.gxyzf: Gwyddion's own XYZ format, detected without being told (its converter loads it as
    'gxyzfile'; a truncated copy is refused), holding every sample of samples.xyz exactly."""
    gwyddionpy = pytest.importorskip("gwyddionpy", reason="the formats extra (gwyddionpy and its converter)")
    yy, xx = np.mgrid[0:32, 0:32]
    np.save(tmp_path / "g.npy", -20e-9 * (((xx % 8) < 4) & ((yy % 8) < 4)))
    r = CliRunner().invoke(main, ["image", str(tmp_path / "g.npy"), "--out", str(tmp_path / "o"), "--no-progress",
                                  "--no-raster", "--no-rrd"])
    assert r.exit_code == 0, r.output
    raw = (tmp_path / "o" / "samples.gxyzf").read_bytes()
    head, _, _ = raw.partition(b"\0")
    fields = dict(line.split(" = ") for line in head.decode().splitlines()[1:])
    assert head.startswith(b"Gwyddion XYZ Field 1.0\n") and fields["NChannels"] == "1"
    data = np.frombuffer(raw[-int(fields["NPoints"]) * 24:], "<f8").reshape(-1, 3)
    xyz = np.loadtxt(tmp_path / "o" / "samples.xyz", comments="#")
    np.testing.assert_allclose(data, xyz, rtol=1e-9, atol=0)            # the text file rounds to 10 digits
    assert (fields["XYUnits"], fields["ZUnits1"], fields["XRes"], fields["YRes"]) == ("m", "m", "32", "32")
    assert gwyddionpy.load(tmp_path / "o" / "samples.gxyzf").source_format == "gxyzfile"
    (tmp_path / "cut.gxyzf").write_bytes(raw[:-8])
    with pytest.raises(gwyddionpy.GwyddionPyError):
        gwyddionpy.load(tmp_path / "cut.gxyzf")
