"""Uncertainty as output: a gmrf run writes its posterior std (npy, png, .gwy channel, Rerun
panel, calibration in the report); a run with another method writes none of it."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.recon.uncertainty import UNCERTAINTY_CHANNEL

UNCERTAINTY_FILES = ("uncertainty.npy", "uncertainty.png")


def _specimen_file(tmp_path, n=64):
    yy, xx = np.mgrid[0:n, 0:n]
    z = -20e-9 * (((xx % 16) < 6) & ((yy % 16) < 6)) + 3e-9 * np.sin(2 * np.pi * xx / 23.0)
    path = tmp_path / "holes.npy"
    np.save(path, z)
    return path


def _run(tmp, recon):
    out = tmp / f"out_{recon}"
    r = CliRunner().invoke(main, ["image", str(_specimen_file(tmp)), "--size", "1um", "--fraction", "0.2",
                                  "--recon", recon, "--out", str(out), "--no-progress", "--json"])
    assert r.exit_code == 0, r.output
    return out, json.loads((out / "report.json").read_text())


@pytest.fixture(scope="module")
def gmrf_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("unc"), "gmrf")


@pytest.fixture(scope="module")
def tps_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("unc_tps"), "tps")


def test_gmrf_run_writes_the_uncertainty_map(gmrf_run):
    from PIL import Image

    out, rep = gmrf_run
    sd = np.load(out / "uncertainty.npy")
    z = np.load(out / "reconstruction.npy")
    assert sd.shape == z.shape and np.all(np.isfinite(sd)) and np.all(sd >= 0) and sd.max() > 0
    un = rep["uncertainty"]
    assert un["available"] and un["method"] == "gmrf" and un["units"] == "m"
    assert un["mean_std_m"] == pytest.approx(float(sd.mean())) and un["max_std_m"] == pytest.approx(float(sd.max()))
    # metres, not nm: of the order of the specimen's heights, not 1e9 times them
    assert sd.max() < 10 * rep["specimen"]["z_range_m"]
    assert set(UNCERTAINTY_FILES) <= set(rep["outputs"])
    with Image.open(out / "uncertainty.png") as im:
        assert im.size[0] > 64 and im.size[1] > 64
    recon_png = np.asarray(Image.open(out / "reconstruction.png").convert("RGB"))
    unc_png = np.asarray(Image.open(out / "uncertainty.png").convert("RGB"))
    assert recon_png.shape != unc_png.shape or np.any(recon_png != unc_png)      # its own picture


def test_gmrf_gwy_has_the_uncertainty_channel(gmrf_run):
    from afmscan.io.read_gwy import read_gwy

    out, rep = gmrf_run
    spec = read_gwy(out / "reconstruction.gwy", channel=UNCERTAINTY_CHANNEL)
    np.testing.assert_allclose(spec.z_m, np.load(out / "uncertainty.npy"), rtol=1e-12, atol=0)
    assert spec.x_size_m == pytest.approx(1e-6) and spec.y_size_m == pytest.approx(1e-6)
    channels = spec.metadata["channels"]                  # after the raster, specimen and sample mask channels
    assert channels[0] == "Height (reconstruction)" and channels[-1] == UNCERTAINTY_CHANNEL
    height = read_gwy(out / "reconstruction.gwy")          # the default channel stays the height
    np.testing.assert_allclose(height.z_m, np.load(out / "reconstruction.npy"), rtol=1e-12, atol=0)


def test_gmrf_report_has_the_calibration(gmrf_run):
    out, rep = gmrf_run
    cal = rep["uncertainty"]["calibration"]
    free = 64 * 64 - len({(round(r), round(c)) for r, c in _samples(out)})
    assert cal["against"] == "specimen" and cal["over"] == "unsampled pixels" and cal["n"] == free
    assert 0.0 <= cal["within_1sigma"] <= cal["within_2sigma"] <= 1.0
    assert cal["mean_std_m"] > 0 and cal["calibrated"] == (
        0.60 <= cal["within_1sigma"] <= 0.76 and 0.90 <= cal["within_2sigma"] <= 0.98)
    md = (out / "report.md").read_text()
    assert "## Uncertainty" in md and f"**{cal['within_1sigma']:.3f}** within ±1σ" in md
    assert f"**{cal['within_2sigma']:.3f}** within ±2σ" in md


def _samples(out):
    import csv

    with open(out / "samples.csv") as f:
        return [(float(r["row"]), float(r["col"])) for r in csv.DictReader(f)]


def _rows(reader, entity):
    import pyarrow as pa

    batches = [c.to_record_batch() for c in reader.stream().filter(content=entity, is_static=True).to_chunks()]
    return pa.Table.from_batches(batches) if batches else None


def test_gmrf_rrd_logs_the_uncertainty_beside_the_reconstruction(gmrf_run):
    from rerun.chunk import RrdReader

    from afmscan.viz.rerun_blueprint import ENTITY

    out, rep = gmrf_run
    reader = RrdReader(str(out / "run.rrd"))
    assert ENTITY["uncertainty"] in set(reader.stream().collect().schema().entity_paths())
    t = _rows(reader, ENTITY["uncertainty"])
    rec = _rows(reader, ENTITY["reconstruction"])
    fmt_u = t.column("DepthImage:format").to_pylist()[0][0]
    fmt_r = rec.column("DepthImage:format").to_pylist()[0][0]
    assert (fmt_u["width"], fmt_u["height"]) == (fmt_r["width"], fmt_r["height"]) == (64, 64)   # same pixels
    lo, hi = t.column("DepthImage:depth_range").to_pylist()[0][0]
    assert lo == 0.0 and hi == pytest.approx(rep["uncertainty"]["max_std_m"] * 1e9, rel=1e-6)   # its own scale, nm
    views = []
    for c in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = c.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            views += [n[0] for n in rb.column("ViewBlueprint:display_name").to_pylist()]
    assert any(n.startswith("σ 0…") and " nm" in n for n in views)


def test_tps_run_has_no_uncertainty(tps_run):
    from rerun.chunk import RrdReader

    from afmscan.io.read_gwy import read_gwy
    from afmscan.viz.rerun_blueprint import ENTITY

    out, rep = tps_run
    for f in UNCERTAINTY_FILES:
        assert not (out / f).exists() and f not in rep["outputs"]
    assert rep["uncertainty"] == {"available": False, "method": "tps",
                                  "why": "no uncertainty: method tps gives none (gmrf gives one)"}
    assert "no uncertainty: method tps gives none (gmrf gives one)" in (out / "report.md").read_text()
    channels = read_gwy(out / "reconstruction.gwy").metadata["channels"]
    assert channels[0] == "Height (reconstruction)" and UNCERTAINTY_CHANNEL not in channels
    reader = RrdReader(str(out / "run.rrd"))
    assert ENTITY["uncertainty"] not in set(reader.stream().collect().schema().entity_paths())


def test_reconstruct_writes_the_uncertainty_and_its_held_out_calibration(gmrf_run, tmp_path):
    out, _ = gmrf_run
    samples = out / "samples.csv"
    r = CliRunner().invoke(main, ["reconstruct", str(samples), "--shape", "64x64", "--method", "gmrf",
                                  "--out", str(tmp_path / "img.npy"), "--json"])
    assert r.exit_code == 0, r.output
    facts = json.loads(r.output)
    un = facts["uncertainty"]
    sd = np.load(tmp_path / "img_uncertainty.npy")
    assert un["available"] and un["file"] == str(tmp_path / "img_uncertainty.npy")
    assert sd.shape == (64, 64) and un["mean_std_m"] == pytest.approx(float(sd.mean()))
    cal = un["calibration"]
    assert cal["against"] == "held-out samples" and cal["kind"] == "paths" and cal["n_held"] > 0
    assert 0.0 <= cal["within_1sigma"] <= cal["within_2sigma"] <= 1.0
    # .gwy: the uncertainty is its second channel, no file beside it
    r = CliRunner().invoke(main, ["reconstruct", str(samples), "--shape", "64x64", "--method", "gmrf",
                                  "--out", str(tmp_path / "img.gwy"), "--pixel-size", "15.625nm",
                                  "--no-calibration"])
    assert r.exit_code == 0, r.output
    assert "written as its channel" in r.output and "calibration not available" in r.output
    from afmscan.io.read_gwy import read_gwy

    np.testing.assert_allclose(read_gwy(tmp_path / "img.gwy", channel=UNCERTAINTY_CHANNEL).z_m.shape, (64, 64))
    assert not (tmp_path / "img_uncertainty.gwy").exists()
    # another method: no uncertainty file, and the reason
    r = CliRunner().invoke(main, ["reconstruct", str(samples), "--shape", "64x64", "--method", "tps",
                                  "--out", str(tmp_path / "tps.npy")])
    assert r.exit_code == 0, r.output
    assert "no uncertainty: method tps gives none (gmrf gives one)" in r.output
    assert not (tmp_path / "tps_uncertainty.npy").exists()


def test_uncertainty_option_gives_another_method_a_calibrated_sigma(gmrf_run, tmp_path):
    """--uncertainty: tps gets a σ (gmrf's shape, calibrated on tps's held-out paths), written and
    checked on held-out paths like gmrf's; gmrf's own report says its σ is the calibrated one."""
    out, rep = gmrf_run
    assert "calibrated on its held-out residuals" in rep["uncertainty"]["sigma"]
    assert rep["uncertainty"]["sigma_calibration"]["applied"]
    r = CliRunner().invoke(main, ["reconstruct", str(out / "samples.csv"), "--shape", "64x64", "--method", "tps",
                                  "--uncertainty", "--out", str(tmp_path / "tps.npy"), "--json"])
    assert r.exit_code == 0, r.output
    un = json.loads(r.output)["uncertainty"]
    sd = np.load(tmp_path / "tps_uncertainty.npy")
    assert un["available"] and un["method"] == "tps" and "gmrf's posterior std as the shape" in un["sigma"]
    assert sd.shape == (64, 64) and np.all(sd > 0) and un["mean_std_m"] == pytest.approx(float(sd.mean()))
    assert un["sigma_calibration"]["shape_from"] == "gmrf"
    cal = un["calibration"]
    assert cal["against"] == "held-out samples" and 0.0 <= cal["within_1sigma"] <= cal["within_2sigma"] <= 1.0
