import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.bench.recon_bench import (evaluate_targets, format_summary, make_cases, prepare_images,
                                       run_recon_bench, write_outputs)
from afmscan.cli import main


@pytest.fixture()
def tiny_images(tmp_path):
    rng = np.random.default_rng(0)
    rr, cc = np.mgrid[0:64, 0:64]
    d = tmp_path / "imgs"
    d.mkdir()
    for k in range(2):
        z = 2e-9 * np.sin((rr + 2 * cc) / (6.0 + k)) + 1e-10 * rr + 5e-11 * rng.standard_normal((64, 64))
        np.save(d / f"synth{k}_m.npy", z.astype(np.float32))
    (d / "index.json").write_text(json.dumps({"synth0_m.npy": {"pixel_size_m": [1e-8, 1e-8]}}))
    return d


def test_bench_tiny_synchronous(tiny_images, tmp_path):
    res = run_recon_bench([tiny_images / "synth0_m.npy", tiny_images / "synth1_m.npy"],
                          fractions=[0.15, 0.3], patterns=["random", "mupath"],
                          methods=["wbp", "linear"], sizes=[64], scheduler="synchronous")
    rows = res["rows"]
    assert len(rows) == 2 * 2 * 2 * 3          # biharmonic added as the reference
    assert {r["method"] for r in rows} == {"wbp", "linear", "biharmonic"}
    for r in rows:
        assert np.isfinite(r["psnr_db"]) and 0 < r["ssim"] <= 1 and r["time_s"] > 0
        assert abs(r["fraction_actual"] - r["fraction"]) < 0.01
        assert (r["mupath_px"] == round(51 * 64 / 512)) if r["pattern"] == "mupath" else r["mupath_px"] is None
    # every method sees the same samples: same seed per image/pattern/fraction
    seeds = {(r["image"], r["pattern"], r["fraction"]): set() for r in rows}
    for r in rows:
        seeds[(r["image"], r["pattern"], r["fraction"])].add(r["seed"])
    assert all(len(s) == 1 for s in seeds.values())
    ids = [t["id"] for t in res["summary"]["targets"]]
    assert ids[:3] == ["T1", "T2", "T3"]
    assert ids[3:] == ["N1", "N2", "N3", "N4"]           # issue 14's, for the one set run
    assert {t["set"] for t in res["summary"]["targets"][3:]} == {"reported"}
    assert res["summary"]["targets"][2]["status"] == "not run"          # no 512 case
    text = format_summary(res)
    assert "T1 [" in text and "biharmonic" in text
    out = write_outputs(res, tmp_path / "out")
    names = {p.name for p in out}
    assert {"results.csv", "results.json", "results.md", "quality_vs_fraction.png", "examples.png"} <= names
    js = json.loads((tmp_path / "out" / "results.json").read_text())
    assert len(js["rows"]) == len(rows)
    assert (tmp_path / "out" / "results.csv").read_text().count("\n") == len(rows) + 1
    with pytest.raises(ValueError, match="--force"):
        write_outputs(res, tmp_path / "out")
    # reproducible: same seeds, same figures
    again = run_recon_bench([tiny_images / "synth0_m.npy"], fractions=[0.15], patterns=["mupath"],
                            methods=["wbp"], sizes=[64], scheduler="synchronous")
    first = [r for r in rows if r["image"] == "synth0" and r["pattern"] == "mupath"
             and r["fraction"] == 0.15 and r["method"] == "wbp"][0]
    assert again["rows"][1]["psnr_db"] == pytest.approx(first["psnr_db"], abs=1e-9) \
        or again["rows"][0]["psnr_db"] == pytest.approx(first["psnr_db"], abs=1e-9)


def test_prepare_images_sizes(tiny_images):
    imgs, skipped = prepare_images([tiny_images / "synth0_m.npy"], [64, 128, 256])
    assert [(i["size"], i["upsampled"]) for i in imgs] == [(64, False), (128, True)]
    assert imgs[1]["pixel_size_m"] == (5e-9, 5e-9) and imgs[1]["z"].shape == (128, 128)
    assert np.allclose(np.median(imgs[0]["z"], axis=1), 0, atol=1e-15)      # levelled
    assert skipped[0]["size"] == 256
    cases = make_cases(imgs, [0.1], ["mupath"], ["wbp"], mupath_px=None)
    assert [c["mupath_px"] for c in cases] == [6, 13]


def test_evaluate_targets_pass_and_miss():
    rows = []
    for img, (pb, tb) in enumerate([(30.0, 1.0), (31.0, 1.2), (29.0, 0.9)]):
        def add(pattern, frac, method, psnr, t, size=256):
            rows.append({"image": f"i{img}", "size": size, "upsampled": False, "pattern": pattern,
                         "fraction": frac, "method": method, "psnr_db": psnr, "ssim": 0.9,
                         "rel_error": 0.1, "time_s": t, "mupath_px": 26 if pattern == "mupath" else None})
        add("random", 0.15, "biharmonic", pb, tb)
        add("random", 0.15, "fast", pb + 0.5, tb / 4)        # PASS: better and 4x faster
        add("random", 0.15, "slow", pb + 2.0, tb / 2)        # MISS: only 2x faster
        for f in (0.1, 0.15):
            add("mupath", f, "biharmonic", pb - 5, tb)
            add("mupath", f, "fast", pb - 5 + 3.5, tb / 4)   # PASS: +3.5 dB
            add("mupath", f, "slow", pb - 5 + (4 if f == 0.15 else 2), tb)   # MISS at 10 %
        add("random", 0.15, "fast", 0, 1.5, size=512)
        add("random", 0.15, "slow", 0, 2.5, size=512)
    s = evaluate_targets(rows, ["fast", "slow", "biharmonic"])
    pick = {(t["id"], t["size"]): t for t in s["targets"] if t["id"].startswith("T")}
    t1, t2 = pick[("T1", 256)], pick[("T2", 256)]
    assert pick[("T1", 512)]["status"] == "not run"           # no biharmonic at 512
    assert t1["methods"]["fast"]["status"] == "PASS" and t1["methods"]["slow"]["status"] == "MISS"
    assert t1["methods"]["fast"]["time_ratio"] == pytest.approx(0.25)
    assert t1["reference"]["psnr_db"] == pytest.approx(30.0)
    assert t2["methods"]["fast"]["status"] == "PASS" and t2["methods"]["slow"]["status"] == "MISS"
    assert t2["methods"]["slow"]["delta_db"]["0.1"] == pytest.approx(2.0)
    t3 = [t for t in s["targets"] if t["id"] == "T3"][0]
    assert t3["methods"]["fast"]["status"] == "PASS" and t3["methods"]["slow"]["status"] == "MISS"


def test_bench_cli_json_and_errors(tiny_images, tmp_path):
    args = ["bench", "recon", "--images", str(tiny_images / "synth0_m.npy"), "--sizes", "64",
            "--fractions", "0.2", "--patterns", "random", "--methods", "bp", "--scheduler",
            "synchronous", "--out", str(tmp_path / "o"), "--json"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert len(out["rows"]) == 2 and out["summary"]["targets"][0]["id"] == "T1"
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2 and "--force" in r.output
    for bad in (["--fractions", "0.2,x"], ["--fractions", "1.5"], ["--methods", "magic"],
                ["--patterns", "spiral"], ["--images", str(tmp_path / "nope")]):
        r = CliRunner().invoke(main, args[:2] + ["--sizes", "64", "--scheduler", "synchronous",
                                                 "--out", str(tmp_path / "p")] + bad
                               + ([] if bad[0] == "--images" else ["--images", str(tiny_images)]))
        assert r.exit_code == 2, (bad, r.output)
        assert r.output.strip().startswith("afmscan: error:") and len(r.output.strip().splitlines()) == 1


def test_bench_local_dask_cluster(tiny_images):
    res = run_recon_bench([tiny_images / "synth1_m.npy"], fractions=[0.2], patterns=["random"],
                          methods=["wbp"], sizes=[64], workers=1)
    assert len(res["rows"]) == 2 and res["config"]["workers"] == 1


def test_issue14_targets_pass_and_miss():
    from afmscan.bench.recon_bench import evaluate_issue14, paired_cases

    rows = []

    def add(img, method, psnr, ssim, t, pattern="random", size=512):
        rows.append({"image": img, "size": size, "upsampled": False, "pattern": pattern,
                     "fraction": 0.1, "method": method, "psnr_db": psnr, "ssim": ssim,
                     "rel_error": 0.1, "time_s": t})
    for img in ("grid", "circles"):            # one calibration, one reported map
        for pat in ("random", "mupath"):
            add(img, "biharmonic", 30.0, 0.80, 9.0, pat)
            add(img, "auto", 32.5, 0.80, 0.9, pat)                 # PASS everything
            add(img, "wbp", 30.5, 0.79, 0.2, pat)                  # SSIM -0.01: N1 MISS
    add("circles", "biharmonic", 30.0, 0.8, 9.0, "random", 256)
    add("circles", "auto", 29.85, 0.8, 1.0, "random", 256)         # -0.15 dB: N1 MISS for auto
    pc = paired_cases(rows, "auto")
    assert len(pc) == 5 and {p["set"] for p in pc} == {"calibration", "reported"}
    t = {(x["id"], x["set"]): x for x in evaluate_issue14(rows, ["auto", "wbp", "biharmonic"])}
    assert t[("N1", "calibration")]["status"] == "PASS"
    assert t[("N1", "reported")]["status"] == "MISS"
    assert t[("N1", "reported")]["methods"]["auto"]["n_fail"] == 1
    assert t[("N1", "calibration")]["methods"]["wbp"]["status"] == "MISS"
    assert t[("N2", "calibration")]["methods"]["auto"]["mean_gain_db"] == pytest.approx(2.5)
    assert t[("N2", "calibration")]["status"] == "PASS"
    assert t[("N2", "reported")]["status"] == "MISS"                    # (2.5 + 2.5 - 0.15) / 3
    assert t[("N2", "reported")]["methods"]["auto"]["mean_gain_db"] == pytest.approx(4.85 / 3)
    assert t[("N3", "calibration")]["methods"]["auto"]["time_ratio"] == pytest.approx(0.1)
    assert t[("N3", "calibration")]["status"] == "PASS"
    assert t[("N4", "calibration")]["methods"]["wbp"]["status"] == "PASS"
    assert t[("N4", "calibration")]["methods"]["auto"]["status"] == "MISS"   # 0.9 s > 0.3 s


def test_bench_real_small_image(shared_data):
    res = run_recon_bench([shared_data / "afm" / "minicircle_small_height_m.npy"], fractions=[0.3],
                          patterns=["random", "mupath"], methods=["wbp"], sizes=[64],
                          scheduler="synchronous")
    assert len(res["rows"]) == 4
    assert all(np.isfinite(r["psnr_db"]) and r["psnr_db"] > 15 for r in res["rows"])
