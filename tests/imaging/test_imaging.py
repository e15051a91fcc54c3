import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.sim.z_feedback import z_follow


def _specimen_file(tmp_path, n=64):
    yy, xx = np.mgrid[0:n, 0:n]
    z = -20e-9 * (((xx % 16) < 6) & ((yy % 16) < 6))      # holes: rows stay mostly top surface
    path = tmp_path / "holes.npy"
    np.save(path, z)
    return path, z


def test_z_follow_is_a_first_order_lag():
    h = np.r_[np.zeros(5), np.ones(2000)]
    out = z_follow(h, 40e-6, 1000.0)
    assert out[0] == 0 and out[4] == 0
    j = np.arange(10)
    np.testing.assert_allclose(out[5 + j], 1 - np.exp(-2 * np.pi * 1000.0 * 40e-6 * (j + 1)), rtol=1e-12)
    assert out[-1] == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_array_equal(z_follow(h, 40e-6, None), h)


@pytest.fixture(scope="module")
def image_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("img")
    spec, z = _specimen_file(tmp)
    out = tmp / "out"
    r = CliRunner().invoke(main, ["image", str(spec), "--size", "1um", "--fraction", "0.2", "--out", str(out),
                                  "--no-progress", "--json"])
    assert r.exit_code == 0, r.output
    return out, json.loads(r.output), z


def test_image_writes_every_output(image_run):
    out, rep, _ = image_run
    for f in ("reconstruction.png", "comparison.png", "reconstruction.npy", "reconstruction.gwy", "samples.csv", "samples.xyz",
              "samples.gxyzf", "report.json", "report.md", "run.rrd"):
        assert (out / f).stat().st_size > 0, f
    assert not list(out.parent.glob(".afmscan-*"))          # no temporary folder left
    saved = json.loads((out / "report.json").read_text())
    t = saved["times_s"]
    assert t["total"] == pytest.approx(sum(t[k] for k in ("move", "engage", "prescan", "scan", "tipup")))
    assert saved["speed_up"] == pytest.approx(saved["raster_time_s"] / t["total"])
    assert saved["equal_time_raster"]["time_s"] == pytest.approx(t["total"], rel=0.01)
    for key in ("psnr_db", "ssim"):
        assert np.isfinite(saved["reconstruction"][key]) and np.isfinite(saved["equal_time_raster"][key])
    assert saved["seed"] == 0 and "afmscan" in saved["versions"]
    assert "Image quality" in (out / "report.md").read_text()


def test_gwy_output_round_trips_with_physical_size(image_run):
    import gwyfile
    from gwyfile.util import get_datafields

    out, rep, _ = image_run
    fields = get_datafields(gwyfile.load(str(out / "reconstruction.gwy")))
    f = next(iter(fields.values()))
    assert f.xreal == pytest.approx(1e-6) and f.yreal == pytest.approx(1e-6)
    np.testing.assert_allclose(f.data, np.load(out / "reconstruction.npy"), rtol=1e-6, atol=1e-15)


def _rows(reader, entity, static=False):
    import pyarrow as pa

    batches = [c.to_record_batch() for c in reader.stream().filter(content=entity, is_static=static).to_chunks()]
    return pa.Table.from_batches(batches) if batches else None


def test_rrd_has_the_expected_entities(image_run):
    from rerun.chunk import RrdReader

    from afmscan.viz.rerun_blueprint import ENTITY

    out, rep, z = image_run
    reader = RrdReader(str(out / "run.rrd"))
    paths = set(reader.stream().collect().schema().entity_paths())
    for key in ("state", "tip", "trail", "samples", "specimen", "reconstruction", "raster", "error", "report"):
        assert ENTITY[key] in paths, key
    for key in ("position", "setpoint", "error_nm", "disturbance", "u", "du", "du_max", "-du_max"):
        for a in "xy":
            assert ENTITY[key].format(a=a) in paths, (key, a)
    assert f"{ENTITY['plan']}/targets" in paths and f"{ENTITY['plan']}/moves" in paths
    n = _rows(reader, ENTITY["position"].format(a="x")).num_rows
    assert 100 < n <= 40_000


def test_rrd_images_share_one_colormap_and_value_range(image_run):
    from rerun.chunk import RrdReader

    from afmscan.viz.rerun_blueprint import ENTITY

    out, rep, _ = image_run
    reader = RrdReader(str(out / "run.rrd"))
    spec = np.load(out / "reconstruction.npy")                     # same grid as the specimen
    ranges, cmaps = {}, {}
    for key in ("specimen", "reconstruction", "raster", "error"):
        t = _rows(reader, ENTITY[key], static=True)
        ranges[key] = t.column("DepthImage:depth_range").to_pylist()[0][0]
        cmaps[key] = t.column("DepthImage:colormap").to_pylist()[0][0]
    assert len(set(cmaps.values())) == 1                           # one colormap (viridis)
    assert ranges["specimen"] == ranges["reconstruction"] == ranges["raster"]
    lo, hi = ranges["specimen"]
    assert hi - lo == pytest.approx(rep["specimen"]["z_range_m"] * 1e9, rel=1e-6)      # the specimen's range, nm
    assert ranges["error"] == pytest.approx([0.0, hi - lo])
    assert spec.shape == tuple(rep["specimen"]["shape"])


def test_rrd_replays_samples_and_states_on_sim_time(image_run):
    from rerun.chunk import RrdReader

    from afmscan.viz.rerun_blueprint import ENTITY

    out, rep, _ = image_run
    reader = RrdReader(str(out / "run.rrd"))
    samples = _rows(reader, ENTITY["samples"])
    counts = [len(p) for p in samples.column("Points2D:positions").to_pylist()]
    t = samples.column("sim_time").to_numpy().astype("int64") / 1e9
    assert sum(counts) == rep["sampling"]["n_samples"]              # each measured pixel once, as increments
    assert len(counts) > 10 and max(counts) < sum(counts) / 5
    assert np.all(np.diff(t) > 0) and t[-1] <= rep["times_s"]["total"]
    states = _rows(reader, ENTITY["state"]).column("StateChange:state").to_pylist()
    assert [s[0] for s in states[:5]] == ["move", "engage", "prescan", "scan", "tipup"]
    assert len(states) == 5 * rep["sampling"]["n_targets"]
    tip = _rows(reader, ENTITY["tip"])
    assert tip.num_rows > 100 and set(x[0] for x in tip.column("Points2D:labels").to_pylist()) <= {
        "move", "engage", "prescan", "scan", "tipup"}
    # the series are in the units their panels name: position in µm, error in nm
    pos = _rows(reader, ENTITY["position"].format(a="x")).column("Scalars:scalars").to_pylist()
    size_um = rep["specimen"]["size_m"][0] * 1e6
    assert -0.1 * size_um < min(p[0] for p in pos) and max(p[0] for p in pos) < 1.1 * size_um
    err = np.array([e[0] for e in _rows(reader, ENTITY["error_nm"].format(a="x")).column("Scalars:scalars")
                    .to_pylist()])
    assert 0.1 < np.median(np.abs(err)) < 1000


def test_rrd_blueprint_names_quantities_and_units(image_run):
    from rerun.chunk import RrdReader

    out, _, _ = image_run
    reader = RrdReader(str(out / "run.rrd"))
    views = []
    for c in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = c.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            views += [(k[0], n[0]) for k, n in zip(rb.column("ViewBlueprint:class_identifier").to_pylist(),
                                                     rb.column("ViewBlueprint:display_name").to_pylist())]
    series = [n for k, n in views if k == "TimeSeries"]
    for a in "xy":
        mine = [n for n in series if n.startswith(a)]
        assert any("position, setpoint (µm)" in n for n in mine)
        assert any(n == f"{a}: error (nm)" for n in mine) and any("disturbance (nm)" in n for n in mine)
        assert any("control u (V)" in n for n in mine)
        assert any("±Δu_max (V)" in n for n in mine)
    assert any(k == "StateTimeline" for k, _ in views)
    images = [n for k, n in views if k == "2D"]
    assert len(images) == 5 and any("PSNR" in n for n in images) and any(" nm" in n for n in images)
    # short enough to show whole at 1600 px wide (the limits measured on a screenshot of the layout)
    from afmscan.viz.rerun_blueprint import TITLE_CHARS

    assert all(len(n) <= TITLE_CHARS["image"] for n in images), images
    assert all(len(n) <= TITLE_CHARS["series"] for n in series), series


def test_rrd_blueprint_plays_the_run_from_its_start(image_run):
    import rerun.blueprint.components as rbc
    from rerun.chunk import RrdReader

    from afmscan.viz.rerun_blueprint import REPLAY_S

    out, rep, _ = image_run
    reader = RrdReader(str(out / "run.rrd"))
    panel = {}
    for c in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = c.to_record_batch()
        for n in rb.schema.names:
            if n.startswith("TimePanelBlueprint:"):
                panel[n.split(":", 1)[1]] = rb.column(n).to_pylist()[0][0]
    assert panel["play_state"] == rbc.PlayState.Playing.value          # not "following" (that opens at the end)
    assert panel["loop_mode"] == rbc.LoopMode.All.value and panel["timeline"] == "sim_time"
    total = rep["times_s"]["total"]
    assert panel["playback_speed"] == pytest.approx(max(1.0, total / REPLAY_S), rel=1e-3)


def test_image_refuses_to_overwrite(image_run, tmp_path):
    out, _, _ = image_run
    spec, _ = _specimen_file(tmp_path)
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    r = CliRunner().invoke(main, ["image", str(spec), "--size", "1um", "--out", str(out), "--no-progress"])
    assert r.exit_code == 2 and "--force" in r.output
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_image_is_seeded(tmp_path):
    spec, _ = _specimen_file(tmp_path, 32)
    reps = []
    for k in range(2):
        out = tmp_path / f"o{k}"
        r = CliRunner().invoke(main, ["image", str(spec), "--size", "0.5um", "--fraction", "0.2", "--out", str(out),
                                      "--no-progress", "--no-rrd", "--no-raster"])
        assert r.exit_code == 0, r.output
        reps.append(np.load(out / "reconstruction.npy"))
    np.testing.assert_array_equal(reps[0], reps[1])


@pytest.mark.parametrize("args,msg", [(["--fraction", "0"], "fraction"), (["--recon", "magic"], "magic"),
                                      (["--size", "5parsec"], "parsec"),
                                      (["--pattern", "random", "--path-offsets"], "--path-offsets applies")])
def test_image_bad_input(tmp_path, args, msg):
    spec, _ = _specimen_file(tmp_path, 32)
    r = CliRunner().invoke(main, ["image", str(spec), "--out", str(tmp_path / "o"), *args])
    assert r.exit_code == 2 and msg in r.output and "Traceback" not in r.output
    assert not (tmp_path / "o").exists()
    r = CliRunner().invoke(main, ["image", str(tmp_path / "missing.png"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "Traceback" not in r.output


def test_a_failing_reconstruction_stops_the_raster_thread(monkeypatch):
    """The equal-time raster runs in a thread beside the reconstruction: an error there stops it."""
    import threading

    from afmscan._shared.errors import InputError
    from afmscan.imaging import run as run_mod
    from afmscan.sim.specimens import cs20ng_grating

    def broken(*a, **k):
        raise InputError("reconstruction refused")

    monkeypatch.setattr(run_mod, "reconstruct", broken)
    with pytest.raises(InputError, match="refused"):
        run_mod.image_specimen(cs20ng_grating((64, 64)), recon="tps", seed=2)
    assert not [t for t in threading.enumerate() if t.name == "afmscan-raster"]


def test_the_raster_beside_the_reconstruction_is_the_raster_after_it(stage_model):
    from afmscan.control import design_controller
    from afmscan.imaging.run import image_specimen
    from afmscan.sim.raster import simulate_raster
    from afmscan.sim.instrument import load_instrument
    from afmscan.sim.specimens import cs20ng_grating
    from afmscan.stage.truth import truth_plant

    run = image_specimen(cs20ng_grating((64, 64)), recon="tps", seed=2)
    rate = run.report["equal_time_raster"]["line_rate_Hz"]
    inst = load_instrument()                            # the run's instrument: the default profile
    tm = inst.timing
    alone = simulate_raster(run.specimen_z_m, run.size_m, design_controller(stage_model), truth_plant(stage_model),
                            rate, "mpc", 3, tm.height_noise_m_rms, z_bandwidth_Hz=tm.z_bandwidth_Hz,
                            z_descent_max_m_per_s=tm.z_descent_max_m_per_s, z_errors=inst.z)
    assert np.array_equal(alone.image_m, run.raster.image_m)
    w = run.report["wall_time_s"]
    assert w["raster"] > 0 and w["raster_wait"] >= 0


def test_the_summary_says_when_the_raster_of_the_same_time_is_better(tmp_path):
    """A smooth specimen that a raster of the same time images better than 30 % linear
    interpolation, on both PSNR and SSIM against the specimen: the summary says so in words."""
    yy, xx = np.mgrid[0:64, 0:64] / 64
    np.save(tmp_path / "s.npy", 10e-9 * np.sin(2 * np.pi * xx) * np.cos(2 * np.pi * yy))
    r = CliRunner().invoke(main, ["image", str(tmp_path / "s.npy"), "--size", "1um", "--fraction", "0.3",
                                  "--instrument", "ideal", "--recon", "linear", "--out", str(tmp_path / "o"),
                                  "--no-progress", "--no-rrd", "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    rc, et = rep["reconstruction"], rep["equal_time_raster"]
    assert et["psnr_db"] > rc["psnr_db"] and et["ssim"] > rc["ssim"]          # the case is what it claims
    r = CliRunner().invoke(main, ["image", str(tmp_path / "s.npy"), "--size", "1um", "--fraction", "0.3",
                                  "--instrument", "ideal", "--recon", "linear", "--out", str(tmp_path / "o2"),
                                  "--no-progress", "--no-rrd"])
    assert "the raster of the same time is better on both" in r.output
