"""A run scored as the instrument would score it: the report's as_instrument part and the summary."""

import numpy as np
import pytest

from afmscan.imaging import image_specimen
from afmscan.sim.specimens import cs20ng_specimen


@pytest.fixture(scope="module")
def spec():
    return cs20ng_specimen((96, 96), 1e-6, pitch_m=250e-9, hole_radius_m=70e-9)


def test_the_report_scores_against_the_reference_and_the_specimen(spec):
    run = image_specimen(spec, pattern="mupath", fraction=0.2, seed=1, recon="bp", scoring=None)
    r = run.report
    a = r["as_instrument"]
    assert r["instrument"]["name"] == "npxy100a-2019"
    assert r["reconstruction"]["path_reference"] == "max"          # auto: a path pattern on this instrument
    assert run.reference_m.shape == run.specimen_z_m.shape
    for part in ("reconstruction", "equal_time_raster"):
        assert np.isfinite(a[part]["psnr_db"]) and 0 < a[part]["ssim"] <= 1
        assert a[part]["compared_shape"][0] <= 96 - 2 * a["protocol"]["crop_px_here"]
    assert a["protocol"]["crop_px_here"] == round(30 * 96 / 512)
    assert a["gain_db"] == pytest.approx(a["reconstruction"]["psnr_db"] - a["equal_time_raster"]["psnr_db"])
    assert a["reference_raster"]["line_rate_Hz"] == 1.0
    # and against the specimen, as before
    assert np.isfinite(r["reconstruction"]["psnr_db"]) and np.isfinite(r["equal_time_raster"]["psnr_db"])


def test_the_ideal_instrument_keeps_its_numbers_and_references_nothing(spec):
    a = image_specimen(spec, pattern="mupath", fraction=0.2, seed=1, instrument="ideal", as_instrument=False)
    b = image_specimen(spec, pattern="mupath", fraction=0.2, seed=1, instrument="ideal")
    assert a.report["reconstruction"]["path_reference"] == "none"
    np.testing.assert_array_equal(a.reconstruction_m, b.reconstruction_m)   # scoring does not touch the run
    assert a.report["as_instrument"] is None and b.report["as_instrument"] is not None


def test_a_raster_run_is_scored_as_a_raster(spec):
    run = image_specimen(spec, pattern="raster", fraction=1.0, line_rate_Hz=10.0, seed=0, equal_time_raster=False)
    a = run.report["as_instrument"]
    assert a["reconstruction"] is None and a["equal_time_raster"] is not None and a["gain_db"] is None


def test_the_summary_says_when_the_raster_wins(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from afmscan.cli import main

    f = tmp_path / "g.npy"
    s = cs20ng_specimen((64, 64), 0.8e-6, pitch_m=250e-9, hole_radius_m=70e-9)
    np.save(f, s.z_m)
    out = CliRunner().invoke(main, ["image", str(f), "--size", "0.8um", "--fraction", "0.15", "--no-rrd",
                                    "--no-progress", "--out", str(tmp_path / "o")])
    assert out.exit_code == 0, out.output
    text = out.output
    assert "as the instrument would score it (npxy100a-2019" in text
    assert "against the specimen itself" in text
    assert ("sub-sampling gains" in text) != ("the raster of the same time wins" in text)
