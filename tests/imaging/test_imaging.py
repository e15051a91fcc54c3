import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.sim.z_feedback import z_follow


def _specimen_file(tmp_path, n=64):
    yy, xx = np.mgrid[0:n, 0:n]
    z = -20e-9 * (((xx % 16) < 6) & ((yy % 16) < 6))      # holes: rows stay mostly top surface
    path = tmp_path / "holes.npy"
    np.save(path, z)
    return path, z


def test_z_follow_is_a_first_order_lag():
    h = np.r_[np.zeros(5), np.ones(2000)]
    out = z_follow(h, 40e-6, 1000.0)
    assert out[0] == 0 and out[4] == 0
    j = np.arange(10)
    np.testing.assert_allclose(out[5 + j], 1 - np.exp(-2 * np.pi * 1000.0 * 40e-6 * (j + 1)), rtol=1e-12)
    assert out[-1] == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_array_equal(z_follow(h, 40e-6, None), h)


@pytest.fixture(scope="module")
def image_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("img")
    spec, z = _specimen_file(tmp)
    out = tmp / "out"
    r = CliRunner().invoke(main, ["image", str(spec), "--size", "1um", "--fraction", "0.2", "--out", str(out),
                                  "--no-progress", "--json"])
    assert r.exit_code == 0, r.output
    return out, json.loads(r.output), z


def test_image_writes_every_output(image_run):
    out, rep, _ = image_run
    for f in ("reconstruction.png", "reconstruction.npy", "reconstruction.gwy", "samples.csv", "report.json",
              "report.md", "run.rrd"):
        assert (out / f).stat().st_size > 0, f
    assert not list(out.parent.glob(".afmscan-*"))          # no temporary folder left
    saved = json.loads((out / "report.json").read_text())
    t = saved["times_s"]
    assert t["total"] == pytest.approx(sum(t[k] for k in ("move", "engage", "prescan", "scan", "tipup")))
    assert saved["speed_up"] == pytest.approx(saved["raster_time_s"] / t["total"])
    assert saved["equal_time_raster"]["time_s"] == pytest.approx(t["total"], rel=0.01)
    for key in ("psnr_db", "ssim"):
        assert np.isfinite(saved["reconstruction"][key]) and np.isfinite(saved["equal_time_raster"][key])
    assert saved["seed"] == 0 and "afmscan" in saved["versions"]
    assert "Image quality" in (out / "report.md").read_text()


def test_gwy_output_round_trips_with_physical_size(image_run):
    import gwyfile
    from gwyfile.util import get_datafields

    out, rep, _ = image_run
    fields = get_datafields(gwyfile.load(str(out / "reconstruction.gwy")))
    f = next(iter(fields.values()))
    assert f.xreal == pytest.approx(1e-6) and f.yreal == pytest.approx(1e-6)
    np.testing.assert_allclose(f.data, np.load(out / "reconstruction.npy"), rtol=1e-6, atol=1e-15)


def test_rrd_has_the_expected_entities(image_run):
    from rerun.chunk import RrdReader

    out, _, _ = image_run
    paths = set(RrdReader(str(out / "run.rrd")).stream().collect().schema().entity_paths())
    for p in ("/specimen/height", "/specimen/planned", "/specimen/actual", "/images/reconstruction",
              "/images/raster", "/images/mask", "/images/error", "/report", "/stage/x/position",
              "/stage/y/setpoint", "/stage/x/du", "/stage/x/du_max", "/stage/y/disturbance"):
        assert p in paths, p
    chunks = RrdReader(str(out / "run.rrd")).stream().filter(content="/stage/x/position",
                                                              is_static=False).to_chunks()
    n = sum(c.to_record_batch().num_rows for c in chunks)
    assert 100 < n <= 20_000


def test_image_refuses_to_overwrite(image_run, tmp_path):
    out, _, _ = image_run
    spec, _ = _specimen_file(tmp_path)
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    r = CliRunner().invoke(main, ["image", str(spec), "--size", "1um", "--out", str(out), "--no-progress"])
    assert r.exit_code == 2 and "--force" in r.output
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_image_is_seeded(tmp_path):
    spec, _ = _specimen_file(tmp_path, 32)
    reps = []
    for k in range(2):
        out = tmp_path / f"o{k}"
        r = CliRunner().invoke(main, ["image", str(spec), "--size", "0.5um", "--fraction", "0.2", "--out", str(out),
                                      "--no-progress", "--no-rrd", "--no-raster"])
        assert r.exit_code == 0, r.output
        reps.append(np.load(out / "reconstruction.npy"))
    np.testing.assert_array_equal(reps[0], reps[1])


@pytest.mark.parametrize("args,msg", [(["--fraction", "0"], "fraction"), (["--recon", "magic"], "magic"),
                                      (["--size", "5parsec"], "parsec")])
def test_image_bad_input(tmp_path, args, msg):
    spec, _ = _specimen_file(tmp_path, 32)
    r = CliRunner().invoke(main, ["image", str(spec), "--out", str(tmp_path / "o"), *args])
    assert r.exit_code == 2 and msg in r.output and "Traceback" not in r.output
    assert not (tmp_path / "o").exists()
    r = CliRunner().invoke(main, ["image", str(tmp_path / "missing.png"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "Traceback" not in r.output
