"""``afmscan identify``: the measured FRF, the simulated sweep, model files and errors."""

import json

import numpy as np
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.stage import load_model


def _run(args):
    return CliRunner().invoke(main, args)


def test_identify_real_frf_json_out_and_plot(shared_data, tmp_path):
    frf = shared_data / "stage" / "npxy100a_x_frf.json"
    out, png = tmp_path / "x.npz", tmp_path / "fit.png"
    r = _run(["identify", str(frf), "--order", "12", "--delay", "9", "--out", str(out),
              "--plot", str(png), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["median_rel_error"] < 0.05 and d["max_rel_error"] > d["median_rel_error"]
    assert d["order"] == 12 and d["delay_samples"] == 9 and d["stable"]
    assert len(d["singular_values"]) >= 12 and d["singular_values"][0] >= d["singular_values"][1]
    assert all({"frequency_Hz", "damping"} <= set(m) for m in d["modes"])
    assert 0.68 < d["dc_gain"] < 0.73
    assert png.stat().st_size > 10000 and png.read_bytes()[:4] == b"\x89PNG"
    # every command reads it as the stage model
    r = _run(["model", "--model", str(out), "--json"])
    assert r.exit_code == 0, r.output
    facts = json.loads(r.output)
    assert facts["order"] == {"x": 12} and facts["delay_samples"] == 9 and facts["stable"]
    assert abs(facts["dc_gain"]["x"] - d["dc_gain"]) < 1e-9


def test_identify_simulate_then_merge_into_two_axes(tmp_path):
    frf_json, x_npz, xy_npz = tmp_path / "sweep.json", tmp_path / "x.npz", tmp_path / "xy.npz"
    r = _run(["identify", "--simulate", "--axis", "x", "--seed", "2", "--save-frf", str(frf_json),
              "--out", str(x_npz), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["source"]["simulated"] and d["source"]["max_du_V"] <= 0.198
    assert d["max_resonance_rel_error"] < 0.02
    assert d["order"] == 12 and d["delay_samples"] == 10
    # the saved sweep is an ordinary FRF file; --no-refine gives the plain ERA model,
    # which goes into the default two-axis model in place of its x axis
    default_npz = tmp_path / "default.npz"
    assert _run(["model", "--save", str(default_npz)]).exit_code == 0
    r = _run(["identify", str(frf_json), "--no-refine", "--merge", str(default_npz),
              "--out", str(xy_npz), "--json"])
    assert r.exit_code == 0, r.output
    d2 = json.loads(r.output)
    assert not d2["refined"] and d2["median_rel_error"] == d2["era_median_rel_error"]
    m = load_model(xy_npz)
    assert m.axis_names == ("x", "y") and m.orders == {"x": 12, "y": 16}
    assert not np.allclose(m.axis("x").A, load_model(default_npz).axis("x").A)


def test_identify_csv_with_sample_period(tmp_path, shared_data):
    from afmscan.stage.frf_io import load_frf, save_frf_csv

    csv = tmp_path / "x.csv"
    save_frf_csv(load_frf(shared_data / "stage" / "npxy100a_x_frf.json"), csv)
    r = _run(["identify", str(csv), "--ts", "40us", "--delay", "10", "--order", "auto", "--no-refine"])
    assert r.exit_code == 0, r.output
    assert "median" in r.output and "suggested order" in r.output


def test_identify_errors_are_one_line(tmp_path):
    for args, msg in ((["identify"], "either an FRF file or --simulate"),
                      (["identify", str(tmp_path / "none.json")], "not found"),
                      (["identify", "--simulate", "--order", "twelve"], "--order"),
                      (["identify", "--simulate", "--axis", "z"], "unknown axis"),
                      (["identify", "--simulate", "--merge", "m.npz"], "--merge needs --out")):
        r = _run(args)
        assert r.exit_code == 2, (args, r.output)
        assert msg in r.output and "Traceback" not in r.output
