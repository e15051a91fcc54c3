"""Issue 27's hardware check: whole μ-paths of a real scan held out and predicted from the rest."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan._shared.errors import InputError
from afmscan.bench.holdout_bench import HARDWARE_SCAN, holdout_check
from afmscan.cli import main
from afmscan.plan.patterns import mupaths


def _scan(tmp_path, n=96):
    """A synthetic μ-path scan in volts (a smooth surface plus a grating)."""
    yy, xx = np.mgrid[:n, :n] / n
    z = 0.02 * np.sin(2 * np.pi * 3 * xx) * np.sin(2 * np.pi * 2 * yy) + 0.01 * xx
    mask = mupaths((n, n), 0.15, 10, seed=1)[0]
    p = tmp_path / "scan.npz"
    np.savez(p, mask=mask, values_V=z[mask])
    return p


def test_the_protocol_on_a_synthetic_scan(tmp_path):
    r = holdout_check(_scan(tmp_path), methods=("tps", "wbp"), every=4, volts_to_m=1.0)
    names = [row["method"] for row in r["rows"]]
    assert names == ["biharmonic", "tps", "wbp"]                   # the reference first
    assert r["rows"][0]["ratio"] == 1.0
    assert 0 < r["n_held_paths"] < r["n_paths"] and r["n_held_samples"] < r["n_samples"]
    assert all(row["holdout_rms_m"] > 0 for row in r["rows"])
    # the same call, the same answer (the hold-out is fixed by the path order)
    assert holdout_check(_scan(tmp_path), methods=("tps",), every=4, volts_to_m=1.0)["rows"][1]["holdout_rms_m"] == \
        r["rows"][1]["holdout_rms_m"]


def test_bad_input_is_a_user_error(tmp_path):
    with pytest.raises(InputError, match="--every"):
        holdout_check(_scan(tmp_path), every=1)
    with pytest.raises(InputError, match="unknown method"):
        holdout_check(_scan(tmp_path), methods=("magic",))
    r = CliRunner().invoke(main, ["bench", "holdout", str(_scan(tmp_path)), "--every", "0"])
    assert r.exit_code == 2 and "--every" in r.output and "Traceback" not in r.output


def test_the_hardware_scan(shared_data):
    """The seed authors' 7 % scan: the weighted DCT predicts held-out paths far better than
    biharmonic (0.67x); auto's default (calibrated evidence) follows it, the fixed preference keeps
    the spline."""
    path = shared_data / HARDWARE_SCAN
    r = CliRunner().invoke(main, ["bench", "holdout", str(path), "--methods", "wbp,auto", "--json"])
    assert r.exit_code == 0, r.output
    rows = {row["method"]: row for row in json.loads(r.output[r.output.index("{"):])["rows"]}
    assert rows["wbp"]["ratio"] < 0.75
    assert rows["auto"]["chose"] != "tps" and rows["auto"]["ratio"] <= rows["wbp"]["ratio"]
    assert rows["auto (preference)"]["chose"] == "tps" and rows["auto (preference)"]["ratio"] > 0.95
