"""``afmscan compare``: the cases, the table, the cache, the Pareto front, the files, bad input."""

import csv

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.imaging.compare import TABLE_COLUMNS, compare_patterns, default_compare_shape, pareto_front
from afmscan.imaging.compare_outputs import COMPARE_FILES, compare_markdown, write_compare_outputs
from afmscan.io.specimen import specimen_from_array
from afmscan._shared.sweeps import SweepRunner


def _z(n=32):
    yy, xx = np.mgrid[0:n, 0:n]
    return -20e-9 * (((xx % 8) < 3) & ((yy % 8) < 3)).astype(float)


def test_pareto_front():
    t = [1, 2, 3, 4, 2.5]
    q = [10, 9, 12, 11, 12]
    assert pareto_front(t, q) == [0, 4]
    assert pareto_front([1, 1], [3, 5]) == [1]


def test_default_shape():
    assert default_compare_shape((512, 512)) == (256, 256)
    assert default_compare_shape((256, 512)) == (128, 256)
    assert default_compare_shape((64, 100)) == (64, 100)


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    spec = specimen_from_array(_z(), 1e-6, source="holes")
    runner = SweepRunner(cache, "synchronous", progress=False)
    res = compare_patterns(spec, ["raster", "spiral", "mupath"], [0.3], [4.0], runner=runner, progress=False)
    return spec, cache, res


def test_compare_rows(compared):
    _, _, res = compared
    assert [r["pattern"] for r in res.rows] == ["mupath", "raster", "spiral"]
    for r in res.rows:
        for k in TABLE_COLUMNS:
            assert k in r, k
        assert r["time_share"] == pytest.approx(r["time_s"] / (32 / 4.0))
        assert r["gain_db"] == pytest.approx(r["psnr_db"] - r["raster_psnr_db"])
        assert np.isfinite(r["psnr_db"]) and 0 < r["ssim"] <= 1
        assert np.isfinite(r["instrument_psnr_db"]) and -1 <= r["instrument_ssim"] <= 1
        assert np.isfinite(r["instrument_gain_db"])
    ras = next(r for r in res.rows if r["pattern"] == "raster")
    assert ras["fraction"] == 1.0 and ras["time_s"] == pytest.approx(8.0) and ras["gain_db"] == 0
    assert ras["instrument_gain_db"] == 0
    sp = next(r for r in res.rows if r["pattern"] == "spiral")
    assert sp["kind"] == "continuous path" and sp["tracking_error_rms_m"] > 0
    assert abs(sp["fraction_visited"] / 0.3 - 1) <= 0.01
    front = pareto_front([r["time_s"] for r in res.rows], [r["psnr_db"] for r in res.rows])
    assert [i for i, r in enumerate(res.rows) if r["pareto"]] == sorted(front)
    assert set(res.images) >= {"specimen", "spiral 0.3 @4Hz", "raster @4Hz", "raster@spiral 0.3 @4Hz"}
    assert res.summary["cache"]["computed"] == 3


def test_compare_flags_aliasing_of_continuous_paths(compared, tmp_path):
    """A continuous row gives its pitch, the specimen's dominant period (the 8 px holes: 250 nm) and
    the flag of afmscan.imaging.aliasing; the target rows give none; the table prints them."""
    from afmscan.imaging.aliasing import dominant_period, path_aliasing

    _, _, res = compared
    sp = next(r for r in res.rows if r["pattern"] == "spiral")
    assert sp["specimen_period_m"] == pytest.approx(8 * 1e-6 / 32, rel=0.01)
    assert 0 < sp["path_pitch_m"] < 1e-6
    flag = path_aliasing(sp["path_pitch_m"], dominant_period(res.images["specimen"], (1e-6, 1e-6)))
    assert (sp["aliased"], sp["aliasing"]) == (flag["aliased"], flag["reason"])
    mp = next(r for r in res.rows if r["pattern"] == "mupath")
    assert mp["path_pitch_m"] is None and mp["aliased"] is None
    md = compare_markdown(res)
    assert "| pitch [nm] | period [nm] | aliased |" in md
    assert f"dominant period, {res.specimen['dominant_period']['period_m'] * 1e9:.1f} nm" in md
    assert f"| {sp['path_pitch_m'] * 1e9:.2f} | {sp['specimen_period_m'] * 1e9:.2f} | " in md


def test_compare_rerun_comes_from_the_cache(compared):
    spec, cache, res = compared
    runner = SweepRunner(cache, "synchronous", progress=False)
    again = compare_patterns(spec, ["raster", "spiral", "mupath", "lissajous"], [0.3], [4.0], runner=runner,
                             progress=False)
    assert again.summary["cache"]["cached"] == 3 and again.summary["cache"]["computed"] == 1
    for a in res.rows:
        b = next(r for r in again.rows if r["label"] == a["label"])
        assert b["psnr_db"] == a["psnr_db"] and b["time_s"] == a["time_s"]
    np.testing.assert_allclose(again.images["spiral 0.3 @4Hz"], res.images["spiral 0.3 @4Hz"], rtol=1e-6)


def test_compare_files(compared, tmp_path):
    _, _, res = compared
    out = tmp_path / "cmp"
    files = write_compare_outputs(res, out)
    for f in COMPARE_FILES:
        assert (out / f).stat().st_size > 0, f
    with open(files["compare.csv"]) as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0])[:7] == ("pattern", "fraction", "line_rate_Hz", "time_s", "psnr_db", "ssim",
                                  "tracking_error_rms_m")
    assert len(rows) == 3
    md = (out / "compare.md").read_text()
    assert "Pareto front" in md and "| spiral |" in md
    from afmscan._shared.errors import InputError

    with pytest.raises(InputError):
        write_compare_outputs(res, out)


@pytest.mark.parametrize("args,msg", [
    (["--patterns", "spiral,hilbert"], "hilbert"),
    (["--patterns", "spiral", "--fractions", "0.95"], "at most 0.7"),
    (["--patterns", "spiral", "--fractions", "0"], "fractions"),
    (["--patterns", "zigzag", "--line-rates", "20000Hz"], "faster than the stage"),
    (["--patterns", "spiral", "--line-rates", "abc"], "line-rates"),
])
def test_compare_bad_input(tmp_path, args, msg):
    spec = tmp_path / "z.npy"
    np.save(spec, _z())
    r = CliRunner().invoke(main, ["compare", str(spec), "--size", "1um", "--out", str(tmp_path / "o"),
                                  "--scheduler", "synchronous", "--cache", str(tmp_path / "c"), *args])
    assert r.exit_code == 2, r.output
    assert msg in r.output and "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_compare_cli_runs(tmp_path):
    spec = tmp_path / "z.npy"
    np.save(spec, _z(24))
    out = tmp_path / "o"
    args = ["compare", str(spec), "--size", "1um", "--patterns", "lines,rosette", "--fractions", "0.3",
            "--line-rates", "6Hz", "--out", str(out), "--scheduler", "synchronous", "--cache", str(tmp_path / "c"),
            "--quiet"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert "| rosette |" in r.output and (out / "compare.png").exists()
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2 and "--force" in r.output


def test_compare_key_depends_on_the_instrument(tmp_path):
    """The cached cases depend on the instrument profile's values, not on where its file is."""
    from afmscan.control import MPCConfig
    from afmscan.imaging.compare import case_key_extra
    from afmscan.sim.instrument import instrument_toml, load_instrument
    from afmscan.stage.npxy100a import npxy100a
    from afmscan.stage.truth import truth_plant

    model = npxy100a()
    spec = specimen_from_array(_z(16), 1e-6)

    def key(inst):
        return case_key_extra(spec, model, truth_plant(model), MPCConfig(), inst)

    copy = tmp_path / "copy.toml"
    copy.write_text(instrument_toml(load_instrument("npxy100a-2019")))
    assert key("ideal") != key("npxy100a-2019")
    assert key("ideal") == key("ideal") == key(load_instrument("ideal"))
    assert key(None) == key("npxy100a-2019") == key(str(copy))
    tweaked = tmp_path / "tweaked.toml"
    tweaked.write_text(copy.read_text().replace("value = 465.0", "value = 466.0"))
    assert load_instrument(str(tweaked)).timing.z_bandwidth_Hz == 466.0
    assert key(str(tweaked)) != key("npxy100a-2019")


def test_compare_instrument_option_runs_the_library_case(tmp_path):
    """``--instrument ideal``: each row is the imaging run on that profile, with its instrument score."""
    from afmscan.imaging import image_specimen
    from afmscan.io.read import read_specimen

    spec = tmp_path / "z.npy"
    np.save(spec, _z(24))
    args = ["compare", str(spec), "--size", "1um", "--patterns", "mupath", "--fractions", "0.3", "--line-rates",
            "6Hz", "--scheduler", "synchronous", "--cache", str(tmp_path / "c"), "--quiet", "--json"]
    r = CliRunner().invoke(main, args + ["--out", str(tmp_path / "o1"), "--instrument", "ideal"])
    assert r.exit_code == 0, r.output
    import json

    d = json.loads(r.output)
    assert d["specimen"]["instrument"]["name"] == "ideal"
    row = d["rows"][0]
    run = image_specimen(read_specimen(spec, size_m=1e-6), pattern="mupath", fraction=0.3, line_rate_Hz=6.0, instrument="ideal")
    rep = run.report
    assert row["time_s"] == rep["times_s"]["total"] and row["psnr_db"] == rep["reconstruction"]["psnr_db"]
    ai = rep["as_instrument"]
    assert row["instrument_psnr_db"] == ai["reconstruction"]["psnr_db"]
    assert row["instrument_ssim"] == ai["reconstruction"]["ssim"] and row["instrument_gain_db"] == ai["gain_db"]
    # another profile is other cases: none comes from the first run's cache
    r = CliRunner().invoke(main, args + ["--out", str(tmp_path / "o2")])
    assert r.exit_code == 0, r.output
    d2 = json.loads(r.output)
    assert d2["summary"]["cache"]["cached"] == 0 and d2["specimen"]["instrument"]["name"] == "npxy100a-2019"
    assert d2["rows"][0]["time_s"] != row["time_s"]
    assert "instrument PSNR [dB]" in (tmp_path / "o2" / "compare.md").read_text()
