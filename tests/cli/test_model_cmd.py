import json

import numpy as np
from click.testing import CliRunner

from afmscan import __version__
from afmscan.cli import main


def test_version_and_help():
    r = CliRunner().invoke(main, ["--version"])
    assert r.exit_code == 0 and __version__ in r.output
    r = CliRunner().invoke(main, ["--help"])
    assert r.exit_code == 0 and "model" in r.output


def test_model_json_keys():
    r = CliRunner().invoke(main, ["model", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["n_states"] == 48
    assert d["order"] == {"x": 12, "y": 16}
    assert d["delay_samples"] == 10
    assert d["Ts_s"] == 40e-6
    assert d["du_max_V"] == 0.198
    assert set(d["dc_gain"]) == {"x", "y"}
    assert 300 < d["first_resonance_Hz"]["x"] < 400


def test_model_save_load_and_plot(tmp_path):
    npz = tmp_path / "m.npz"
    png = tmp_path / "f.png"
    r = CliRunner().invoke(main, ["model", "--save", str(npz), "--plot", str(png)])
    assert r.exit_code == 0, r.output
    assert png.stat().st_size > 10000 and png.read_bytes()[:4] == b"\x89PNG"
    r = CliRunner().invoke(main, ["model", "--model", str(npz), "--json"])
    assert r.exit_code == 0
    assert json.loads(r.output)["n_states"] == 48


def test_bad_model_file_one_line_error(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, A=np.eye(3))
    r = CliRunner().invoke(main, ["model", "--model", str(bad)])
    assert r.exit_code == 2
    assert "lacks keys" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(main, ["model", "--model", str(tmp_path / "missing.npz")])
    assert r.exit_code == 2 and "not found" in r.output


def test_model_error_against_measured_frf(shared_data):
    r = CliRunner().invoke(main, ["model", "--json", "--measured",
                                  str(shared_data / "stage" / "npxy100a_x_frf.json")])
    assert r.exit_code == 0, r.output
    e = json.loads(r.output)["x_fit_to_measured_frf"]
    assert e["band_Hz"] == [10.0, 5000.0] and e["median_rel_error"] <= 0.10
