"""``afmscan image --pattern P`` for every pattern, and the recording of a continuous path."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.cli.options import PATTERN_CHOICES
from afmscan.plan.planner import PATTERNS


def _specimen(tmp_path, n=32):
    yy, xx = np.mgrid[0:n, 0:n]
    z = -20e-9 * (((xx % 8) < 3) & ((yy % 8) < 3))
    path = tmp_path / "holes.npy"
    np.save(path, z)
    return path


def test_cli_spells_every_pattern():
    assert tuple(PATTERN_CHOICES) == tuple(PATTERNS)


@pytest.mark.parametrize("pattern", PATTERNS)
def test_image_every_pattern(tmp_path, pattern):
    spec = _specimen(tmp_path)
    out = tmp_path / "o"
    r = CliRunner().invoke(main, ["image", str(spec), "--size", "1um", "--pattern", pattern, "--fraction", "0.25",
                                  "--line-rate", "4Hz", "--out", str(out), "--no-progress", "--no-rrd",
                                  "--no-raster", "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    assert rep["sampling"]["pattern"] == pattern
    assert np.isfinite(rep["reconstruction"]["psnr_db"])
    if pattern != "raster":
        assert abs(rep["sampling"]["fraction"] - 0.25) <= 0.01
    if rep["path"]:
        assert rep["sampling"]["kind"] == "continuous path"
        assert rep["tracking"]["rms_m"] > 0 and rep["tracking"]["max_m"] >= rep["tracking"]["rms_m"]
        assert rep["path"]["line_rate_equivalent_Hz"] == pytest.approx(4.0)
        assert rep["times_s"]["scan"] == pytest.approx(rep["path"]["duration_s"], abs=1e-4)
    assert (out / "reconstruction.npy").exists()


def test_path_run_records_the_path(tmp_path):
    from rerun.chunk import RrdReader

    spec = _specimen(tmp_path)
    out = tmp_path / "o"
    r = CliRunner().invoke(main, ["image", str(spec), "--size", "1um", "--pattern", "lissajous", "--fraction", "0.3",
                                  "--frame-time", "0.3s", "--out", str(out), "--no-progress", "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    assert rep["path"]["duration_s"] == pytest.approx(0.3, abs=1e-4)
    paths = set(RrdReader(str(out / "run.rrd")).stream().collect().schema().entity_paths())
    for p in ("/scan/plan/path", "/scan/trail", "/stage/x/position/setpoint", "/stage/y/position/position",
              "/images/raster"):
        assert p in paths, p
    assert "continuous path" in (out / "report.md").read_text()


@pytest.mark.parametrize("args,msg", [
    (["--pattern", "spiral", "--fraction", "0.95"], "at most 0.7"),
    # 30 um (the later --size wins): 60 mm/s is over the stage's 17.5 mm/s before the sampling limit
    (["--pattern", "spiral", "--size", "30um", "--line-rate", "500Hz"], "faster than the stage can move"),
    (["--pattern", "mupath", "--frame-time", "1s"], "frame-time"),
    (["--pattern", "zigzag", "--frame-time", "-1s"], "frame-time"),
])
def test_image_path_bad_input(tmp_path, args, msg):
    spec = _specimen(tmp_path)
    r = CliRunner().invoke(main, ["image", str(spec), "--size", "1um", "--out", str(tmp_path / "o"), *args])
    assert r.exit_code == 2, r.output
    assert msg in r.output and "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("pattern", ["mupath", "spiral"])
def test_image_preview_and_lead_options(tmp_path, pattern):
    """--preview --lead reach the scan and the equal-time raster: the same scan time, less
    tracking error; without them the report says the reference was fed as it comes (the default).
    The moves between targets start from a slightly different state after a fed ramp, so their
    settle tests may end a sample or a few ms apart (docs/patterns.md)."""
    spec = _specimen(tmp_path)
    reps = {}
    for name, flags in (("off", []), ("on", ["--preview", "--lead"])):
        out = tmp_path / name
        r = CliRunner().invoke(main, ["image", str(spec), "--size", "5um", "--pattern", pattern, "--fraction", "0.2",
                                      "--line-rate", "10Hz", "--out", str(out), "--no-progress", "--no-rrd", "--json",
                                      *flags])
        assert r.exit_code == 0, r.output
        reps[name] = json.loads(r.output)
    off, on = reps["off"], reps["on"]
    assert off["controller"]["feed"]["preview"] is False and off["controller"]["feed"]["lead"] is False
    assert on["controller"]["feed"]["preview"] is True and on["controller"]["feed"]["lead_samples"]["x"] > 40
    for k in ("engage", "prescan", "scan", "tipup"):
        assert on["times_s"][k] == off["times_s"][k]
    assert on["times_s"]["total"] == pytest.approx(off["times_s"]["total"], rel=0.02)
    assert on["tracking"]["rms_m"] < 0.2 * off["tracking"]["rms_m"]
    assert on["equal_time_raster"]["tracking_error_rms_m"] < off["equal_time_raster"]["tracking_error_rms_m"]
