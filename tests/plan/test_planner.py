import csv
import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.plan.ordering import order_targets, travel_m
from afmscan.plan.planner import plan_scan, save_plan_csv, target_lengths_px


@pytest.mark.parametrize("pattern", ["random", "mupath", "lines", "raster"])
def test_plan_in_bounds_unique_fraction(pattern):
    p = plan_scan((128, 96), (4e-6, 5e-6), pattern, 0.15, seed=3)
    s = p.segments
    assert np.all(s[:, 0] >= 0) and np.all(s[:, 0] < 128)
    assert np.all(s[:, 1] >= 0) and np.all(s[:, 1] + s[:, 2] <= 96)
    # no pixel measured twice
    cover = np.zeros((128, 96), int)
    for r, c, L in s:
        cover[r, c:c + L] += 1
    assert cover.max() == 1
    np.testing.assert_array_equal(cover.astype(bool), p.mask)
    if pattern == "raster":
        assert p.fraction == 1.0
    else:
        assert abs(p.fraction - 0.15) < 0.02
    assert np.all(p.starts_m <= np.array(p.size_m)) and np.all(p.ends_m >= 0)


def test_plan_seeded():
    a = plan_scan((64, 64), 2e-6, "mupath", 0.2, seed=1)
    b = plan_scan((64, 64), 2e-6, "mupath", 0.2, seed=1)
    c = plan_scan((64, 64), 2e-6, "mupath", 0.2, seed=2)
    np.testing.assert_array_equal(a.segments, b.segments)
    assert not np.array_equal(a.mask, c.mask)


def test_mupath_length_from_metres():
    p = plan_scan((512, 512), 5e-6, "mupath", 0.1, seed=0)
    assert set(p.segments[:, 2]) == {51}          # 500 nm at 9.77 nm per pixel
    assert set(plan_scan((512, 512), 5e-6, "mupath", 0.1, seed=0, mupath_length_m=1e-6).segments[:, 2]) == {102}


@pytest.mark.parametrize("width_m", [0.327e-6, 50e-6])
def test_the_default_mupath_length_is_a_share_of_the_width(width_m):
    """A 0.327 µm scan (where an absolute 500 nm did not fit in a row) and a 50 µm one plan with the
    defaults: a tenth of the width, as the paper's 500 nm is of its 5 µm."""
    from afmscan.plan.planner import MUPATH_LENGTH_OF_WIDTH

    p = plan_scan((64, 64), width_m, "mupath", 0.1, seed=0)
    assert set(p.segments[:, 2]) == {round(MUPATH_LENGTH_OF_WIDTH * 64)}
    r = CliRunner().invoke(main, ["plan", "--shape", "64x64", "--size", f"{width_m}m"])
    assert r.exit_code == 0, r.output


def test_orderings_shorten_travel():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 1e-6, (400, 2))
    rand = travel_m(pts, pts, rng.permutation(400))
    greedy = travel_m(pts, pts, order_targets(pts, pts, "greedy"))
    opt = travel_m(pts, pts, order_targets(pts, pts, "greedy+2opt"))
    assert opt <= greedy < 0.3 * rand
    p = plan_scan((128, 128), 5e-6, "random", 0.1, seed=0)
    assert p.travel_m == min(p.travel_by_ordering_m.values())


def test_plan_csv(tmp_path):
    p = plan_scan((32, 32), 1e-6, "random", 0.1, seed=0)
    path = tmp_path / "plan.csv"
    save_plan_csv(p, path)
    rows = list(csv.DictReader(open(path)))
    assert len(rows) == p.n_targets and float(rows[0]["x_start_m"]) == p.starts_m[0, 0]
    with pytest.raises(ValueError, match="exists"):
        save_plan_csv(p, path)


def test_plan_cli_json():
    r = CliRunner().invoke(main, ["plan", "--shape", "128x128", "--size", "2um", "--pattern", "mupath",
                                  "--fraction", "0.1", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["n_targets"] > 0 and abs(d["fraction"] - 0.1) < 0.01
    t = d["times_s"]
    assert t["total"] == pytest.approx(sum(t[k] for k in ("move", "engage", "prescan", "scan", "tipup")))
    assert d["raster_time_s"] == 128.0


@pytest.mark.parametrize("args,msg", [(["--fraction", "0"], "fraction"), (["--fraction", "1.5"], "fraction"),
                                      (["--size", "-5um"], "size"), (["--size", "5parsec"], "parsec"),
                                      (["--shape", "axb"], "shape")])
def test_plan_cli_bad_input(args, msg):
    r = CliRunner().invoke(main, ["plan", *args])
    assert r.exit_code == 2 and msg in r.output and "Traceback" not in r.output


@pytest.mark.parametrize("pattern", ["random", "mupath", "lines", "raster"])
def test_target_lengths_are_the_plans_targets_before_ordering(pattern):
    plan = plan_scan((48, 64), 4e-6, pattern, 0.15, seed=3)
    got = target_lengths_px((48, 64), 4e-6, pattern, 0.15, seed=3)
    assert sorted(got.tolist()) == sorted(plan.segments[:, 2].tolist())
