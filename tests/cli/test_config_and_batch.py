"""``--config FILE.toml`` for image and compare, ``afmscan image FILES...`` and the help texts'
defaults (the library owns them: the options default to None and their help quotes the constants)."""

import csv
import json
import re

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.imaging import ImageConfig
from afmscan.imaging.run_budget import run_seconds
from afmscan.io.read import read_specimen

_FAST = ["--no-progress", "--no-raster", "--no-rrd", "--recon", "linear", "--instrument", "ideal"]


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def _grating(path, n=32):
    yy, xx = np.mgrid[0:n, 0:n]
    np.save(path, -20e-9 * (((xx % 8) < 4) & ((yy % 8) < 4)))
    return path


def _help(command):
    res = CliRunner().invoke(main, [command, "--help"], terminal_width=400)
    assert res.exit_code == 0, res.output
    return " ".join(res.output.split())


def _option_help(text, option):
    """The help text of ``option`` in a --help printout (up to the next option)."""
    m = re.search(rf"(?:^| ){re.escape(option)}[ /=,]\S*(.*?)(?= --[a-z]|$)", text)
    assert m, f"{option} not in the help"
    return m.group(1)


def _hz(v):
    return f"{v:g}Hz"


def test_help_texts_quote_the_library_defaults():
    from afmscan.control import MPCConfig
    from afmscan.imaging import compare
    from afmscan.imaging.config import ImageConfig
    from afmscan.io.specimen import DEFAULT_WIDTH_M, DEFAULT_Z_RANGE_M
    from afmscan.plan.adaptive import DEFAULT_FIRST_ROUND, DEFAULT_ROUND_SIZE
    from afmscan.recon.api import DEFAULT_METHOD

    d, mpc = ImageConfig(), MPCConfig()
    for command in ("image", "compare"):
        text = _help(command)
        expect = {"--controller": d.controller, "--level": d.levelling, "--seed": str(d.seed),
                  "--recon": DEFAULT_METHOD, "--horizon": str(mpc.horizon), "--gamma": f"{mpc.gamma:g}",
                  "--j-max": str(mpc.J_max), "--first-round": f"{DEFAULT_FIRST_ROUND:g}",
                  "--round-size": f"{DEFAULT_ROUND_SIZE:g}", "--size": f"{DEFAULT_WIDTH_M * 1e6:g}um",
                  "--z-range": f"{DEFAULT_Z_RANGE_M * 1e9:g}nm"}
        if command == "image":
            expect.update({"--pattern": d.pattern, "--fraction": f"{d.fraction:g}", "--line-rate": _hz(d.line_rate_Hz),
                           "--path-reference": d.path_reference})
        else:
            expect.update({"--fractions": ",".join(f"{f:g}" for f in compare.DEFAULT_FRACTIONS),
                           "--line-rates": ",".join(_hz(v) for v in compare.DEFAULT_LINE_RATES_HZ),
                           "--shape": str(compare.DEFAULT_MAX_SIDE)})
        for opt, value in expect.items():
            h = _option_help(text, opt)
            after = h[h.lower().find("default"):] if "default" in h.lower() else ""
            assert re.search(rf"(?<![\w.]){re.escape(value)}(?!\w|\.\d)", after), \
                f"{command} {opt}: {value!r} not quoted as the default in {h!r}"
            assert "[default:" not in h, f"{command} {opt} has a click default: the library owns it"


def test_config_sets_options_and_the_command_line_wins(tmp_path):
    spec = _grating(tmp_path / "g.npy")
    cfg = tmp_path / "run.toml"
    cfg.write_text('fraction = 0.25\nseed = 3\nline-rate = "4Hz"\nsize = "2um"\nlevel = "none"\n')
    res = CliRunner().invoke(main, ["image", str(spec), "--config", str(cfg), "--seed", "5", "--out", "run"] + _FAST)
    assert res.exit_code == 0, res.output
    r = json.loads((tmp_path / "run" / "report.json").read_text())
    assert r["seed"] == 5                                 # the command line over the file
    assert r["sampling"]["fraction_target"] == 0.25
    assert r["line_rate_Hz"] == 4.0
    assert r["specimen"]["size_m"][0] == pytest.approx(2e-6)
    assert r["specimen"]["levelled"] == "none"
    assert (tmp_path / "run" / "config.toml").read_bytes() == cfg.read_bytes()
    assert r["config_file"]["text"] == cfg.read_text()
    assert r["config_file"]["settings"]["fraction"] == 0.25
    assert "config.toml" in r["outputs"]


@pytest.mark.parametrize("command", ["image", "compare"])
def test_config_refuses_an_unknown_key_naming_it(tmp_path, command):
    spec = _grating(tmp_path / "g.npy")
    cfg = tmp_path / "bad.toml"
    cfg.write_text("seed = 1\nfractoin = 0.3\n")
    res = CliRunner().invoke(main, [command, str(spec), "--config", str(cfg), "--out", "o"])
    assert res.exit_code == 2
    assert "'fractoin'" in res.output and len(res.output.strip().splitlines()) == 1, res.output
    assert not (tmp_path / "o").exists()


def test_config_bad_toml_is_one_line(tmp_path):
    spec = _grating(tmp_path / "g.npy")
    cfg = tmp_path / "bad.toml"
    cfg.write_text("fraction = \n")
    res = CliRunner().invoke(main, ["image", str(spec), "--config", str(cfg)])
    assert res.exit_code == 2 and "not valid TOML" in res.output and len(res.output.strip().splitlines()) == 1


def test_config_read_is_bounded(tmp_path):
    """A --config file is read up to a limit: a huge one is refused in one line, naming the limit."""
    from afmscan.imaging.job import MAX_CONFIG_BYTES

    spec = _grating(tmp_path / "g.npy")
    cfg = tmp_path / "big.toml"
    cfg.write_text("# " + "x" * MAX_CONFIG_BYTES + "\nseed = 1\n")
    res = CliRunner().invoke(main, ["image", str(spec), "--config", str(cfg)])
    assert res.exit_code == 2 and str(MAX_CONFIG_BYTES) in res.output, res.output
    assert len(res.output.strip().splitlines()) == 1


def test_compare_takes_its_options_from_a_config(tmp_path):
    """compare's options from the file: a bad value there is refused as the option's (no work done)."""
    spec = _grating(tmp_path / "g.npy")
    cfg = tmp_path / "c.toml"
    cfg.write_text('patterns = ["mupath", "hexagons"]\nsize = "2um"\n')
    res = CliRunner().invoke(main, ["compare", str(spec), "--config", str(cfg), "--out", "o"])
    assert res.exit_code == 2 and "hexagons" in res.output, res.output
    assert not (tmp_path / "o").exists()


def test_batch_writes_a_folder_per_file_and_one_summary(tmp_path):
    a = _grating(tmp_path / "a.npy")
    b = _grating(tmp_path / "b.npy", 40)
    res = CliRunner().invoke(main, ["image", str(a), str(b), "--size", "2um", "--fraction", "0.2", "--out", "batch"]
                             + _FAST)
    assert res.exit_code == 0, res.output
    out = tmp_path / "batch"
    for stem in ("a", "b"):
        assert (out / stem / "report.json").is_file() and (out / stem / "comparison.png").is_file()
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["file"] for r in rows] == ["a.npy", "b.npy"]
    assert [r["px"] for r in rows] == ["32x32", "40x40"]
    for r, stem in zip(rows, "ab"):
        rep = json.loads((out / stem / "report.json").read_text())
        assert float(r["recon PSNR vs specimen (dB)"]) == pytest.approx(rep["reconstruction"]["psnr_db"])
        assert r["status"] == "ok"
    md = (out / "summary.md").read_text()
    assert "vs specimen" in md and md in res.output.replace("\r", "")


def test_batch_stops_on_a_bad_file_before_any_run(tmp_path):
    a = _grating(tmp_path / "a.npy")
    bad = tmp_path / "bad.npy"
    bad.write_bytes(b"not an npy file")
    res = CliRunner().invoke(main, ["image", str(a), str(bad), "--size", "2um", "--out", "batch"] + _FAST)
    assert res.exit_code == 2
    assert str(bad) in res.output and len(res.output.strip().splitlines()) == 1, res.output
    assert not (tmp_path / "batch").exists()


def test_batch_refuses_two_files_of_one_name_and_one_file_options(tmp_path):
    (tmp_path / "x").mkdir()
    a, b = _grating(tmp_path / "a.npy"), _grating(tmp_path / "x" / "a.npy")
    res = CliRunner().invoke(main, ["image", str(a), str(b), "--size", "2um", "--out", "batch"] + _FAST)
    assert res.exit_code == 2 and "both write" in res.output
    res = CliRunner().invoke(main, ["image", str(a), str(tmp_path / "g.npy"), "--view"])
    assert res.exit_code == 2


def test_batch_refuses_existing_run_folders_before_any_run(tmp_path):
    a, b = _grating(tmp_path / "a.npy"), _grating(tmp_path / "b.npy")
    (tmp_path / "batch" / "b").mkdir(parents=True)
    (tmp_path / "batch" / "b" / "mine.txt").write_text("keep")
    res = CliRunner().invoke(main, ["image", str(a), str(b), "--size", "2um", "--out", "batch"] + _FAST)
    assert res.exit_code == 2 and str(b) in res.output
    assert not (tmp_path / "batch" / "a").exists()


def test_compare_runs_from_a_config_and_records_it(tmp_path):
    spec = _grating(tmp_path / "g.npy")
    cfg = tmp_path / "c.toml"
    cfg.write_text('patterns = ["mupath"]\nfractions = [0.2]\nsize = "2um"\nscheduler = "synchronous"\n'
                   'recon = "linear"\ninstrument = "ideal"\nquiet = true\n')
    res = CliRunner().invoke(main, ["compare", str(spec), "--config", str(cfg), "--fractions", "0.3", "--out", "o",
                                    "--cache", str(tmp_path / "cache")])
    assert res.exit_code == 0, res.output
    out = json.loads((tmp_path / "o" / "compare.json").read_text())
    assert [r["fraction"] for r in out["rows"]] == [0.3]            # the command line over the file
    assert out["specimen"]["recon"] == "linear" and out["specimen"]["instrument"]["name"] == "ideal"
    assert out["summary"]["config_file"]["text"] == cfg.read_text()
    assert (tmp_path / "o" / "config.toml").read_text() == cfg.read_text()


def test_batch_bounds_the_specimens_it_holds_by_the_memory_budget(tmp_path, monkeypatch):
    # 64² float64 maps: 32 KiB each; one run needs about 750 KiB (its scan), 40 maps 1.25 MiB
    files = [str(_grating(tmp_path / f"m{i:02d}.npy", n=64)) for i in range(40)]
    monkeypatch.setenv("AFMSCAN_MAX_MEMORY", "1MiB")
    res = CliRunner().invoke(main, ["image", *files[:2], "--size", "2um", "--out", "few"] + _FAST)
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["image", *files, "--size", "2um", "--out", "batch"] + _FAST)
    assert res.exit_code == 2, res.output
    line = res.output.strip()
    assert len(line.splitlines()) == 1 and "specimens held" in line and "AFMSCAN_MAX_MEMORY" in line, line
    assert not (tmp_path / "batch").exists()


def test_batch_bounds_its_runs_time_by_the_time_budget(tmp_path, monkeypatch):
    # the runs of a batch follow one another: the sum of their estimates (each as its stages
    # check it, afmscan.imaging.run_budget) is checked before the first run
    files = [str(_grating(tmp_path / f"m{i:02d}.npy", n=64)) for i in range(6)]
    spec = read_specimen(files[0], size_m=2e-6)
    one = run_seconds(spec, ImageConfig(recon="linear", instrument="ideal", equal_time_raster=False))
    monkeypatch.setenv("AFMSCAN_MAX_TIME", f"{3.5 * one:.6f}")
    opts = ["--size", "2um"] + _FAST
    res = CliRunner().invoke(main, ["image", *files[:3], "--out", "three"] + opts)
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["image", *files, "--out", "six"] + opts)
    assert res.exit_code == 2, res.output
    line = res.output.strip()
    assert len(line.splitlines()) == 1 and "m03.npy" in line and "4 runs" in line and "AFMSCAN_MAX_TIME" in line, line
    assert not (tmp_path / "six").exists()
