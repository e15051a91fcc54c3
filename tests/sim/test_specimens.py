"""Synthetic specimens (afmscan.sim.specimens), the 'afmscan sample' command and samples/."""

import json
import pathlib

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.io import read_specimen
from afmscan.sim.specimens import (Artefacts, apply_artefacts, cs20ng_grating, dna_strands, line_grating,
                                   make_specimen, particles, tip_dilate)

SAMPLES = pathlib.Path(__file__).resolve().parents[2] / "samples"


@pytest.mark.parametrize("kind", ["grating", "cs20ng", "lines", "dna", "particles"])
def test_generators_are_seeded_and_deterministic(kind):
    a = make_specimen(kind, (96, 96), seed=3, artefacts=True)
    b = make_specimen(kind, (96, 96), seed=3, artefacts=True)
    c = make_specimen(kind, (96, 96), seed=4, artefacts=True)
    np.testing.assert_array_equal(a.z_m, b.z_m)
    assert not np.array_equal(a.z_m, c.z_m)
    assert a.metadata["kind"] == kind and a.metadata["seed"] == 3 and "artefacts" in a.metadata
    assert a.source == f"synthetic:{kind}"


def test_cs20ng_grating_geometry():
    s = cs20ng_grating((500, 500), 5e-6)      # 10 nm pixels: 500 nm pitch = 50 px
    z = s.z_m
    assert z.min() == pytest.approx(-20e-9) and z.max() == 0.0
    assert z.mean() == pytest.approx(-20e-9 * 0.25, rel=1e-9)      # 250 nm holes on 500 nm pitch
    # holes start 125 nm into each cell, mid-pixel: 24 full pixels + 2 half pixels per period
    assert np.isclose(z, -20e-9, rtol=0, atol=1e-21).mean() == pytest.approx(0.48 ** 2)
    assert np.isclose(z, -10e-9, rtol=0, atol=1e-21).any()
    np.testing.assert_allclose(z[:, :50], z[:, 50:100])             # periodic in x ...
    np.testing.assert_allclose(z[:50], z[50:100])                   # ... and y
    assert s.pixel_size_m == pytest.approx((1e-8, 1e-8))
    # area-averaged edges: a pixel half over a hole edge sits half way
    half = cs20ng_grating((4, 20), (1e-6, 0.2e-6), pitch_m=0.5e-6, feature_m=0.25e-6)
    assert set(np.round(half.z_m[0] * 1e9, 6)) <= {0.0, -10.0, -20.0}
    pill = cs20ng_grating((100, 100), 1e-6, pattern="pillars")
    assert pill.z_m.min() == 0.0 and pill.z_m.max() == pytest.approx(20e-9)
    chess = cs20ng_grating((100, 100), 1e-6, pattern="chessboard")
    assert chess.z_m.mean() == pytest.approx(-10e-9, rel=1e-6)


def test_line_grating_and_non_square_pixels():
    s = line_grating((50, 200), (5e-6, 5e-6))
    assert s.pixel_size_m == pytest.approx((1e-7, 2.5e-8))
    assert np.ptp(s.z_m, axis=0).max() == 0          # ridges run along y
    assert s.z_m.mean() == pytest.approx(10e-9, rel=1e-6)
    h = line_grating((100, 100), 5e-6, orientation="horizontal")
    assert np.ptp(h.z_m, axis=1).max() == 0


def test_dna_strands_shape_and_height():
    s = dna_strands((256, 256), 1e-6, seed=0)
    assert s.z_m.max() == pytest.approx(2e-9, rel=0.02) and s.z_m.min() == 0.0
    covered = (s.z_m > 1e-9).mean()           # strands of ~8 nm FWHM cover a few % of the area
    assert 0.005 < covered < 0.15
    assert s.metadata["params"]["n_strands"] == 8
    few = dna_strands((128, 128), 1e-6, n_strands=1, seed=5)
    assert few.metadata["params"]["n_strands"] == 1


def test_particles_are_spherical_caps():
    s = particles((256, 256), 2e-6, seed=1)
    caps = s.metadata["params"]
    assert caps["n_placed"] > 20
    assert 10e-9 < s.z_m.max() < 150e-9 and s.z_m.min() == 0.0


def test_tip_dilation_parabola_and_artefacts():
    z = np.zeros((41, 41))
    z[20, 20] = 10e-9
    d = tip_dilate(z, 1e-9, 5e-9)                 # a spike images as the tip: h - r^2 / 2R
    r2 = ((np.arange(41) - 20) * 1e-9) ** 2
    np.testing.assert_allclose(d[20], np.maximum(10e-9 - r2 / 10e-9, 0.0), atol=1e-18)
    clean = cs20ng_grating((128, 128), 1.28e-6)
    tipped = apply_artefacts(clean, Artefacts(tilt=(0, 0), row_noise_m=0, white_noise_m=0))
    assert np.all(tipped.z_m >= clean.z_m - 1e-18)    # a tip only ever hides depth
    assert (tipped.z_m < -19.9e-9).mean() < (clean.z_m < -19.9e-9).mean()
    full = make_specimen("grating", (128, 128), 1.28e-6, artefacts=True)
    resid = full.levelled().z_m - tipped.levelled().z_m
    assert np.std(resid) < 0.5e-9                     # levelling removes tilt and row offsets


def test_bad_generator_arguments():
    with pytest.raises(ValueError, match="unknown specimen kind 'holes'; use one of grating"):
        make_specimen("holes")
    with pytest.raises(ValueError, match="at least 2 rows"):
        make_specimen("grating", (1, 64))
    with pytest.raises(ValueError, match="pattern"):
        cs20ng_grating(pattern="stripes")


# ------------------------------------------------------------------------------- the command
@pytest.mark.parametrize("ext", [".png", ".npy", ".gwy", ".gsf"])
def test_sample_command_writes_every_format(tmp_path, ext):
    out = tmp_path / f"s{ext}"
    r = CliRunner().invoke(main, ["sample", "--kind", "grating", "--shape", "64x128", "--size", "2um",
                                  "--seed", "1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "wrote" in r.output
    spec = read_specimen(out, size_m=2e-6)
    want = make_specimen("grating", (64, 128), 2e-6, seed=1)
    assert spec.shape == (64, 128)
    assert (spec.x_size_m, spec.y_size_m) == pytest.approx((2e-6, 1e-6))
    np.testing.assert_allclose(spec.z_m, want.z_m, atol=2e-9 * 20e-9 if ext != ".png" else 20e-9 / 65535)


def test_sample_command_json_preview_and_force(tmp_path):
    out, prev = tmp_path / "d.gwy", tmp_path / "d_fig.png"
    args = ["sample", "--kind", "dna", "--shape", "64", "--seed", "2", "--artefacts", "--out", str(out),
            "--preview", str(prev), "--json"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    res = json.loads(r.output)
    assert res["shape"] == [64, 64] and res["x_size_m"] == pytest.approx(1e-6) and res["artefacts"] is True
    assert prev.stat().st_size > 1000
    first = out.read_bytes()
    r = CliRunner().invoke(main, args)            # exists, no --force
    assert r.exit_code == 2 and "exists; use --force" in r.output
    assert out.read_bytes() == first
    r = CliRunner().invoke(main, args + ["--force", "--seed", "9"])
    assert r.exit_code == 0 and out.read_bytes() != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.gwy", "d_fig.png"]   # no temp files


@pytest.mark.parametrize("args,msg", [
    (["--out", "x.jpg"], "use a file name ending in .png, .npy, .gwy, .gsf"),
    (["--shape", "1x64", "--out", "x.npy"], "at least 2 rows"),
    (["--shape", "5000x5000", "--out", "x.npy"], "above the limit"),
    (["--size", "5parsec", "--out", "x.npy"], "unknown length unit"),
    (["--kind", "holes", "--out", "x.npy"], "holes"),
])
def test_sample_command_bad_input(tmp_path, args, msg):
    r = CliRunner().invoke(main, ["sample"] + [a if not a.startswith("x.") else str(tmp_path / a) for a in args])
    assert r.exit_code == 2, r.output
    assert msg in r.output
    assert len(r.output.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())


# ----------------------------------------------------------------------------- shipped files
SHIPPED = {
    # file: (kind, shape, size, artefacts, z_min, z_max)
    "cs20ng_5um.png": ("cs20ng", (512, 512), 5e-6, False, -23.0e-9, 0.0),
    "cs20ng_grating_5um.png": ("grating", (512, 512), 5e-6, False, -20e-9, 0.0),
    "cs20ng_grating_5um_artefacts.png": ("grating", (512, 512), 5e-6, True, -24.0e-9, 4.19e-9),
    "cs20ng_grating_5um_256.gwy": ("grating", (256, 256), 5e-6, False, -20e-9, 0.0),
    "lines_5um_256.gsf": ("lines", (256, 256), 5e-6, False, 0.0, 20e-9),
    "dna_1um_256.npy": ("dna", (256, 256), 1e-6, False, 0.0, 2e-9),
    "particles_2um_256_artefacts.gwy": ("particles", (256, 256), 2e-6, True, -1.90e-9, 63.7e-9),
}


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_samples_load_and_regenerate(name):
    kind, shape, size, art, zmin, zmax = SHIPPED[name]
    spec = read_specimen(SAMPLES / name, size_m=size)
    assert spec.shape == shape
    assert (spec.x_size_m, spec.y_size_m) == pytest.approx((size, size))
    assert spec.z_m.min() == pytest.approx(zmin, abs=0.05e-9)       # the table in samples/README.md
    assert spec.z_m.max() == pytest.approx(zmax, abs=0.05e-9)
    again = make_specimen(kind, shape, size, seed=0, artefacts=art)
    tol = (zmax - zmin) / 65535 if name.endswith(".png") else 1e-6 * (zmax - zmin)
    np.testing.assert_allclose(spec.z_m, again.z_m, rtol=0, atol=tol)


def test_samples_folder_is_small():
    total = sum(p.stat().st_size for p in SAMPLES.iterdir() if p.is_file())
    assert total < 3 * 2 ** 20
    assert (SAMPLES / "README.md").is_file()
