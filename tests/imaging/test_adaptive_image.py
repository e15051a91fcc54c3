"""``--pattern adaptive`` through the commands: image (report, samples, recording), plan, scan, compare."""

import csv
import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main


def _specimen(tmp_path, n=64):
    yy, xx = np.mgrid[0:n, 0:n]
    z = -20e-9 * (((xx % 16) < 6) & ((yy % 16) < 6))
    path = tmp_path / "holes.npy"
    np.save(path, z)
    return path


def _rows(reader, entity, static=False):
    import pyarrow as pa

    batches = [c.to_record_batch() for c in reader.stream().filter(content=entity, is_static=static).to_chunks()]
    return pa.Table.from_batches(batches) if batches else None


@pytest.fixture(scope="module")
def adaptive_image(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("adapt")
    spec = _specimen(tmp)
    out = tmp / "out"
    r = CliRunner().invoke(main, ["image", str(spec), "--size", "2um", "--pattern", "adaptive", "--fraction", "0.15",
                                  "--round-size", "0.2", "--line-rate", "4Hz", "--out", str(out), "--no-progress",
                                  "--no-raster", "--json"])
    assert r.exit_code == 0, r.output
    return out, json.loads(r.output)


def test_report_has_the_rounds_and_charges_the_computing(adaptive_image):
    out, rep = adaptive_image
    ad = rep["adaptive"]
    assert rep["sampling"]["pattern"] == "adaptive" and ad["pipelined"]
    assert ad["counts"] == [r["n_targets"] for r in ad["rounds"]] and sum(ad["counts"]) == rep["sampling"]["n_targets"]
    assert ad["config"]["round_size"] == 0.2 and ad["config"]["first_round"] == 0.4
    t = rep["times_s"]
    assert t["total"] == pytest.approx(sum(t[k] for k in ("move", "engage", "prescan", "scan", "tipup", "compute")))
    assert t["compute"] == pytest.approx(sum(r["wait_s"] for r in ad["rounds"]))
    assert ad["compute_cpu_s"] > 0
    md = (out / "report.md").read_text()
    assert "## Adaptive rounds" in md and "a priori (spread out)" in md and "| compute |" in md
    with open(out / "samples.csv") as fh:
        rows = list(csv.DictReader(fh))
    rounds = {int(r["round"]) for r in rows}
    assert rounds == set(range(ad["n_rounds"]))


def test_recording_shows_the_rounds_on_the_timeline(adaptive_image):
    from rerun.chunk import RrdReader

    from afmscan.viz.rerun_blueprint import ENTITY

    out, rep = adaptive_image
    reader = RrdReader(str(out / "run.rrd"))
    paths = set(reader.stream().collect().schema().entity_paths())
    assert ENTITY["round"] in paths and ENTITY["estimate"] in paths
    lane = _rows(reader, ENTITY["round"])
    names = [s[0] for s in lane.column("StateChange:state").to_pylist()]
    t = lane.column("sim_time").to_numpy().astype("int64") / 1e9
    n = rep["adaptive"]["n_rounds"]
    assert names == [f"round {k + 1}" for k in range(n)]
    starts = [r["t_start_s"] for r in rep["adaptive"]["rounds"]]
    np.testing.assert_allclose(t, starts, atol=1e-3)                 # each round begins where the report says
    est = _rows(reader, ENTITY["estimate"])
    te = est.column("sim_time").to_numpy().astype("int64") / 1e9
    chosen = [r["t_start_s"] for r in rep["adaptive"]["rounds"] if not r["a_priori"]]
    np.testing.assert_allclose(np.sort(te), chosen, atol=1e-6)       # one estimate per round chosen from data
    views = []
    for c in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = c.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            views += [n[0] for n in rb.column("ViewBlueprint:display_name").to_pylist()]
    assert any("adaptive round" in v for v in views) and any(v.startswith("round's estimate · ") for v in views)


def test_plan_and_scan_take_the_adaptive_pattern(tmp_path):
    r = CliRunner().invoke(main, ["plan", "--pattern", "adaptive", "--shape", "64x64", "--size", "2um",
                                  "--fraction", "0.1", "--mupath-length", "250nm", "--json"])
    assert r.exit_code == 0, r.output
    p = json.loads(r.output)
    assert p["pattern"] == "adaptive" and sum(p["rounds"]["counts"]) == p["n_targets"]
    assert p["times_s"]["total"] > 0
    spec = _specimen(tmp_path)
    r = CliRunner().invoke(main, ["scan", "--specimen", str(spec), "--pattern", "adaptive", "--shape", "64x64",
                                  "--size", "2um", "--fraction", "0.1", "--mupath-length", "250nm", "--line-rate", "4Hz",
                                  "--no-pipeline", "--no-progress", "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.output)
    assert s["pattern"] == "adaptive" and len(s["rounds"]) == len(p["rounds"]["counts"]) - 1   # first round whole
    assert s["times_s"]["compute"] == pytest.approx(sum(x["wait_s"] for x in s["rounds"]))
    assert s["times_s"]["compute"] > 0 and not s["stats"]["adaptive"]["pipelined"]


@pytest.mark.parametrize("args,msg", [
    (["image", "{spec}", "--pattern", "adaptive", "--round-size", "0"], "--round-size"),
    (["image", "{spec}", "--pattern", "adaptive", "--first-round", "1.5"], "--first-round"),
    (["image", "{spec}", "--pattern", "mupath", "--round-size", "0.2"], "apply to --pattern adaptive"),
    (["plan", "--pattern", "random", "--first-round", "0.2"], "apply to --pattern adaptive"),
    (["scan", "--specimen", "{spec}", "--pattern", "lines", "--no-pipeline"], "apply to --pattern adaptive"),
    (["compare", "{spec}", "--patterns", "mupath", "--round-size", "0.2", "--out", "{out}"], "add adaptive"),
    # the default μ-paths are a tenth of the width (3 of 32 px): at most 10 x 3 / 32 = 0.9375 packs
    (["image", "{spec}", "--pattern", "adaptive", "--fraction", "0.95", "--size", "0.7um"], "out of reach"),
])
def test_bad_adaptive_options_are_one_line_errors(tmp_path, args, msg):
    spec = _specimen(tmp_path, 32)
    out = tmp_path / "o"
    argv = [a.format(spec=spec, out=out) for a in args]
    if argv[0] == "image":
        argv += ["--out", str(out), "--no-progress"] + ([] if "--size" in argv else ["--size", "1um"])
    r = CliRunner().invoke(main, argv)
    assert r.exit_code == 2, r.output
    assert msg in r.output and "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1
    assert not out.exists()
