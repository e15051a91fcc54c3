"""``afmscan bench image``: the phase table's arithmetic, caches and targets (process runs stubbed)."""

import json

import pytest

from afmscan.bench import image_bench


def _fake_runs(monkeypatch, walls, reports):
    calls = []

    def run(args, env, timeout_s):
        calls.append((list(args), env))
        if args == ["--help"]:
            return 0.1, ""
        i = len([c for c in calls if c[0] != ["--help"]]) - 1
        return walls[i], json.dumps(reports[i])

    monkeypatch.setattr(image_bench, "_run", run)
    return calls


def _report(read, write, total, **phases):
    w = {"read": read, "write": write, "total": total, **phases}
    return {"wall_time_s": w, "times_s": {"total": 31.8},
            "reconstruction": {"method": "auto", "psnr_db": 30.0, "ssim": 0.9}}


def test_phase_table_and_targets(monkeypatch, tmp_path):
    spec = tmp_path / "s.png"
    spec.write_bytes(b"x")
    reports = [_report(0.1, 0.5, 8.0, design=1.0, scan=5.0, reconstruct=2.0),
               _report(0.1, 0.4, 3.0, design=0.0, scan=2.0, reconstruct=1.0),
               _report(0.1, 0.6, 4.0, design=0.0, scan=3.0, reconstruct=1.0)]
    calls = _fake_runs(monkeypatch, [9.6, 4.0, 5.2], reports)
    r = image_bench.bench_image(spec, runs=2)
    assert r["first"]["startup"] == pytest.approx(9.6 - 8.6)
    assert r["first"]["total"] == 9.6 and r["first"]["scan"] == 5.0
    assert r["warm"]["total"] == pytest.approx(4.6)             # median of the two warm runs
    assert r["warm"]["startup"] == pytest.approx(0.5)           # median of 0.5 and 0.5
    assert r["speed_vs_scan"] == pytest.approx(31.8 / 4.6)
    assert r["targets"] == {"warm <= 5 s": True, "first run <= 10 s": True, "--help <= 0.2 s": True}
    runs = [c for c in calls if c[0] != ["--help"]]
    # every run a fresh process with the same private caches, and its own output folder
    assert len({c[1]["NUMBA_CACHE_DIR"] for c in runs}) == 1
    assert len({c[1]["AFMSCAN_CACHE_DIR"] for c in runs}) == 1
    outs = [c[0][c[0].index("--out") + 1] for c in runs]
    assert len(set(outs)) == 3 and all("--json" in c[0] for c in runs)


def test_a_slow_first_run_misses(monkeypatch, tmp_path):
    spec = tmp_path / "s.png"
    spec.write_bytes(b"x")
    reports = [_report(0.1, 0.5, 12.0), _report(0.1, 0.5, 6.0)]
    _fake_runs(monkeypatch, [13.0, 7.0], reports)
    r = image_bench.bench_image(spec, runs=1)
    assert r["targets"]["first run <= 10 s"] is False and r["targets"]["warm <= 5 s"] is False


def test_missing_specimen_is_an_input_error(tmp_path):
    with pytest.raises(ValueError, match="SPECIMEN"):
        image_bench.bench_image(tmp_path / "nope.png")
