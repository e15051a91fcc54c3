import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan._shared.errors import InputError
from afmscan.bench.adaptive_bench import _match, bench_adaptive, format_markdown
from afmscan.cli import main


def test_match_bisects_to_the_smallest_fraction_that_reaches_the_reference():
    calls = []

    def psnr(f):                     # rises with the fraction; reaches 30 dB at f = 0.0734
        calls.append(f)
        return 30.0 + 100 * (f - 0.0734)

    known = {f: psnr(f) for f in (0.05, 0.1, 0.15)}
    calls.clear()
    f, pts = _match(psnr, 30.0, known, tol=0.005)
    assert 0.0734 <= f <= 0.0734 + 0.005 and pts[f] >= 30.0
    assert all(p < 30.0 for g, p in pts.items() if g < f)
    assert len(calls) <= 4
    f2, _ = _match(psnr, 100.0, known, hi_max=0.3)   # never reached up to 30 %
    assert f2 is None


def test_match_on_psnr_and_ssim_needs_both():
    def score(f):                    # PSNR reaches 30 dB at 0.0734, SSIM 0.9 only at 0.12
        return 30.0 + 100 * (f - 0.0734), 0.9 + (f - 0.12)

    known = {f: score(f) for f in (0.05, 0.1, 0.15)}
    f, pts = _match(score, (30.0, 0.9), known, tol=0.005)
    assert 0.12 <= f <= 0.125 and pts[f][1] >= 0.9


def _maps(tmp_path):
    rng = np.random.default_rng(0)
    d = tmp_path / "maps"
    d.mkdir()
    yy, xx = np.mgrid[0:32, 0:32] / 32
    np.save(d / "grid_topo_fwd_m.npy", 10e-9 * (np.sin(12 * xx + 8 * yy) > 0))          # a calibration name
    np.save(d / "blobs_height_m.npy", 5e-9 * np.exp(-((xx - 0.4) ** 2 + (yy - 0.5) ** 2) / 0.02)
            + 0.2e-9 * rng.standard_normal((32, 32)))
    return d


def test_bench_runs_both_plans_on_the_same_seeds_and_tabulates(tmp_path):
    from afmscan.bench.recon_bench import discover_images

    res = bench_adaptive(discover_images([_maps(tmp_path)]), size=32, size_m=2e-6, figure_map="blobs")
    names = [r["image"] for r in res["rows"]]
    assert sorted(names) == ["blobs", "grid"]
    for r in res["rows"]:
        assert r["set"] == ("calibration" if r["image"] == "grid" else "reported")
        for k in ("0.05", "0.1", "0.15"):
            a, f = r["adaptive"][k], r["fixed"][k]
            assert a["seed"] == f["seed"] and a["n_targets"] == f["n_targets"]
            # the motion is deterministic; the wait charged for computing depends on the machine's load
            # (on these 32 px maps a round scans in ~0.1 s), so it is checked against its own CPU time
            assert a["time_s"] - a["wait_s"] == pytest.approx(f["time_s"], rel=0.15)
            assert 0 <= a["wait_s"] <= a["compute_cpu_s"] + 1e-9 and np.isfinite(a["psnr_db"]) and np.isfinite(f["psnr_db"])
            # which candidate the default reconstruction chose, for both plans (a noise-level map's
            # plans can differ by that alone)
            assert {a["recon_method"], f["recon_method"]} <= {"tps", "wbp", "bp", "bp-tv", "blend", "hybrid"}
        m = r["match"]
        assert m["reference_fraction"] == 0.15 and (m["fraction"] is None or m["psnr_db"] >= m["reference_psnr_db"])
        b = m["psnr_and_ssim"]
        assert b["fraction"] is None or (b["psnr_db"] >= m["reference_psnr_db"] and b["ssim"] >= m["reference_ssim"])
        assert b["fraction"] is None or m["fraction"] is None or b["fraction"] >= m["fraction"] - 0.005
        per = res["summary"]["per_map"][r["image"]]
        assert per["pass"] == (per["psnr_gain_db"] >= 1 and per["ssim_gain"] >= 0 and per["time_ratio"] <= 1.05)
        gains = [r["adaptive"][k]["psnr_db"] - r["fixed"][k]["psnr_db"] for k in ("0.05", "0.1", "0.15")]
        ratios = [r["adaptive"][k]["time_s"] / r["fixed"][k]["time_s"] for k in ("0.05", "0.1", "0.15")]
        assert per["min_gain_all_fractions_db"] == min(gains)
        assert per["no_loss"] == (min(gains) >= -0.1 and max(ratios) <= 1.05)
    assert res["summary"]["no_loss_reported"] == res["summary"]["per_map"]["blobs"]["no_loss"]
    md = format_markdown(res)
    assert "## Target at 10%" in md and "## Matching fraction" in md and "| blobs | reported |" in md
    assert "never below fixed by more than 0.1 dB" in md
    assert res["figure"]["name"] == "blobs"


def test_bench_cli_writes_its_files_and_refuses_bad_input(tmp_path):
    d = _maps(tmp_path)
    out = tmp_path / "o"
    args = ["bench", "adaptive", "--images", str(d), "--size", "32", "--field", "2um", "--maps", "blobs",
            "--figure-map", "blobs", "--out", str(out)]
    r = CliRunner().invoke(main, args + ["--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output[r.output.index("{"):])
    assert set(data["written"]) == {"results.json", "results.md", "rounds.png"}
    assert (out / "rounds.png").stat().st_size > 10_000
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2 and "--force" in r.output
    r = CliRunner().invoke(main, args[:-2] + ["--out", str(tmp_path / "p"), "--fractions", "0.05,0.1"])
    assert r.exit_code == 2 and "--fractions must include 0.15" in r.output
    r = CliRunner().invoke(main, args[:-2] + ["--out", str(tmp_path / "q"), "--rule", "slads"])
    assert r.exit_code == 2 and "rule must be one of std_slope, erd" in r.output
    with pytest.raises(InputError, match="--maps"):
        from afmscan.bench.recon_bench import discover_images

        bench_adaptive(discover_images([d]), size=32, maps=["nope"])
