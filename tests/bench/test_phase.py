import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan._shared.errors import InputError
from afmscan.bench.donoho_tanner import dt_curve, dt_rho, statistical_dimension
from afmscan.bench.phase_bench import bench_phase, dt_check, fit_logistic, run_phase, serving_delta
from afmscan.bench.phase_families import PWC_K_SLACK, gradient_support, make_image, score
from afmscan.bench.phase_real import best_k_terms
from afmscan.bench.phase_transition import PhaseConfig, check_config, pattern_mask
from afmscan.cli import main
from afmscan._shared.sweeps import SweepRunner

TINY = dict(n_side=16, n_delta=3, delta_range=(0.2, 0.6), n_rho=4, rho_range=(0.05, 0.5), trials=2,
            patterns=("random", "mupath"), methods=("bp", "tv"), iterations=200, seed=3)


# -- the Donoho-Tanner reference ------------------------------------------------------------------

def _dimension_by_quadrature(eps):
    """D(eps) from its definition, the Gaussian integral by quadrature and tau on a fine grid."""
    from scipy.integrate import quad

    def obj(tau):
        tail = quad(lambda u: (u - tau) ** 2 * math.exp(-0.5 * u * u) / math.sqrt(2 * math.pi), tau, np.inf)[0]
        return eps * (1 + tau * tau) + (1 - eps) * 2 * tail

    taus = np.linspace(0.0, 6.0, 601)
    vals = [obj(t) for t in taus]
    i = int(np.argmin(vals))
    from scipy.optimize import minimize_scalar

    lo, hi = taus[max(i - 1, 0)], taus[min(i + 1, len(taus) - 1)]
    return minimize_scalar(obj, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}).fun


@pytest.mark.parametrize("eps", [0.01, 0.1, 0.3, 0.7])
def test_statistical_dimension_matches_its_definition(eps):
    assert statistical_dimension(eps) == pytest.approx(_dimension_by_quadrature(eps), abs=1e-8)


def test_dt_curve_known_values():
    # Donoho & Tanner's weak threshold of the cross-polytope: rho_W(0.5) = 0.3848..., rho_W(0.1) = 0.1893...
    assert dt_rho(0.5) == pytest.approx(0.385, abs=1e-3)
    assert dt_rho(0.1) == pytest.approx(0.189, abs=1e-3)
    # the defining identity: D(rho delta) = delta
    for d in (0.05, 0.3, 0.8):
        assert statistical_dimension(dt_rho(d) * d) == pytest.approx(d, abs=1e-10)


def test_dt_curve_limits_and_monotone():
    r = dt_curve(np.linspace(0.01, 0.99, 50))
    assert np.all(np.diff(r) > 0)
    assert dt_rho(0.999) > 0.95                      # rho -> 1 as delta -> 1
    for d in (1e-4, 1e-6, 1e-8):                     # rho ~ 1 / (2 ln(1/delta)) as delta -> 0
        assert dt_rho(d) * 2 * math.log(1 / d) == pytest.approx(1.0, abs=0.05)
    with pytest.raises(InputError):
        dt_rho(1.0)


# -- the logistic fit -----------------------------------------------------------------------------

def test_logistic_fit_recovers_a_known_transition():
    rng = np.random.default_rng(7)
    r50, slope, trials = 0.4, 25.0, 200
    rho = np.linspace(0.1, 0.7, 13)
    p = 1 / (1 + np.exp(slope * (rho - r50)))
    wins = rng.binomial(trials, p)
    fit = fit_logistic(rho, wins, np.full(rho.size, trials))
    # standard error of rho50 from the Fisher information: 1 / (slope sqrt(sum t p (1-p)))
    se = 1 / (slope * math.sqrt(np.sum(trials * p * (1 - p))))
    assert fit["status"] == "fit"
    assert abs(fit["rho50"] - r50) < 4 * se
    assert fit["slope"] == pytest.approx(slope, rel=0.3)


def test_logistic_fit_on_separated_cells_is_the_midpoint_and_bounded():
    assert fit_logistic([0.1, 0.2, 0.3], [5, 0, 0], [5, 5, 5])["rho50"] == pytest.approx(0.15)
    # quasi-separation (a partial cell, then zeros): rho50 lies inside the gap, not at the partial cell's edge
    f = fit_logistic([0.1, 0.2, 0.3, 0.4], [6, 5, 0, 0], [6, 6, 6, 6])
    assert f["status"] == "fit" and 0.205 < f["rho50"] < 0.3
    assert fit_logistic([0.1, 0.2], [3, 3], [3, 3])["status"] == "all-success"


# -- the families, masks and configuration --------------------------------------------------------

def test_families_reach_their_sparsity_and_score():
    rng = np.random.default_rng(0)
    from afmscan.recon.operators import dct2

    x, k = make_image("dct", 16, 12, rng)
    assert np.count_nonzero(np.abs(dct2(x)) > 1e-12) == k == 12
    assert score("dct", x, x + 1e-3 * np.linalg.norm(x) / 16)[0]
    y, k2 = make_image("pwc", 32, 60, rng)
    assert gradient_support(y) == k2 and k2 <= 60 + PWC_K_SLACK
    assert not score("pwc", y, np.zeros_like(y))[0]


def test_pattern_masks_have_the_fraction():
    rng = np.random.default_rng(1)
    for p in ("random", "mupath", "lines", "spiral"):
        m = pattern_mask(p, 32, 0.3, rng)
        assert m.shape == (32, 32) and abs(m.mean() - 0.3) < 0.06, p


@pytest.mark.parametrize("kw, word", [({"n_side": 4}, "--size"), ({"delta_range": (0.6, 0.2)}, "--deltas"),
                                      ({"patterns": ("raster",)}, "--patterns"), ({"methods": ("nope",)}, "--methods"),
                                      ({"trials": 0}, "--trials"), ({"rho_range": (0.1, 1.5)}, "--rhos")])
def test_check_config_refuses_bad_input(kw, word):
    with pytest.raises(InputError, match=word):
        check_config(PhaseConfig(**{**TINY, **kw}))


# -- runs -----------------------------------------------------------------------------------------

def test_seeded_runs_are_identical_and_the_cache_resumes(tmp_path):
    cfg = check_config(PhaseConfig(**TINY))
    a = run_phase(cfg, SweepRunner(tmp_path / "a", "synchronous", progress=False))
    b = run_phase(cfg, SweepRunner(tmp_path / "b", "synchronous", progress=False))

    def strip(r):
        return json.dumps({p: {m: [{k: v for k, v in c.items() if k not in ("seconds", "cpu_s")} for c in cs] for m, cs in ms.items()}
                           for p, ms in r["cases"].items()}, sort_keys=True)

    assert strip(a) == strip(b)
    assert a["cache"]["computed"] == 3 * 2 * 2
    again = SweepRunner(tmp_path / "a", "synchronous", progress=False)
    c = run_phase(cfg, again)
    assert c["cache"]["computed"] == 0 and c["cache"]["cached"] == 12 and strip(c) == strip(a)
    other = run_phase(PhaseConfig(**{**TINY, "seed": 4}), SweepRunner(tmp_path / "a", "synchronous", progress=False))
    assert other["cache"]["computed"] == 12 and strip(other) != strip(a)


def test_random_bp_follows_the_dt_curve_on_a_small_grid(tmp_path):
    # 24^2 px, three columns: a coarse version of the issue's check (tolerance widened for the small n and grid)
    cfg = check_config(PhaseConfig(n_side=24, n_delta=3, delta_range=(0.2, 0.5), n_rho=14, rho_range=(0.05, 0.7),
                                   trials=4, patterns=("random",), methods=("bp",), iterations=1000, seed=0))
    res = bench_phase(cfg, SweepRunner(tmp_path, "synchronous", progress=False), psnr_db=30.0)
    chk = res["dt_check"]
    assert chk["unfitted"] == 0 and len(chk["columns"]) == 3
    assert chk["max_abs_drho"] < 0.1
    assert dt_check(res, method="wbp") is None


def test_serving_delta_uses_the_fitted_curve():
    cols = [{"delta": 0.5, "fit": {"rho50": None, "status": "all-success"}, "cells": [{"rho": 0.9, "ran": True}]},
            {"delta": 0.2, "fit": {"rho50": 0.1, "status": "fit"}, "cells": []}]
    assert serving_delta(0.01, cols) == 0.2
    assert serving_delta(0.4, cols) == 0.5
    assert serving_delta(0.6, cols) is None


# -- the command ----------------------------------------------------------------------------------

def _tiny_args(out, cache):
    return ["bench", "phase", "--size", "16", "--delta-steps", "2", "--deltas", "0.3,0.6", "--rho-steps", "3",
            "--rhos", "0.05,0.4", "--trials", "2", "--patterns", "random", "--methods", "bp,tv", "--iterations", "100",
            "--no-maps", "--scheduler", "synchronous", "--cache", str(cache), "--out", str(out), "--quiet"]


def test_cli_runs_a_tiny_grid_and_writes_its_outputs(tmp_path):
    out = tmp_path / "phase"
    r = CliRunner().invoke(main, _tiny_args(out, tmp_path / "cache"))
    assert r.exit_code == 0, r.output
    assert "Donoho-Tanner check" in r.output
    data = json.loads((out / "phase.json").read_text())
    assert set(data["cases"]["random"]) == {"bp", "tv"} and len(data["cases"]["random"]["bp"]) == 2
    assert data["config"]["n_side"] == 16 and len(data["dt_curve"]["delta"]) == len(data["dt_curve"]["rho"])
    for f in ("phase.png", "phase-probability.png"):
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = CliRunner().invoke(main, _tiny_args(out, tmp_path / "cache"))      # an existing --out needs --force
    assert again.exit_code == 2
    forced = CliRunner().invoke(main, _tiny_args(out, tmp_path / "cache") + ["--force", "--json"])
    assert forced.exit_code == 0
    js = json.loads(forced.output)
    assert js["cache"]["computed"] == 0 and js["cache"]["cached"] == 4          # resumed from the cache


@pytest.mark.parametrize("extra, word", [(["--size", "4"], "--size"), (["--deltas", "0.5"], "--deltas"),
                                         (["--patterns", "raster"], "--patterns"), (["--methods", "xx"], "--methods"),
                                         (["--rho-steps", "1"], "--rho-steps"), (["--psnr", "-3"], "--psnr"),
                                         (["--workers", "1000"], "--workers")])
def test_cli_refuses_bad_input_with_exit_2(tmp_path, extra, word):
    r = CliRunner().invoke(main, _tiny_args(tmp_path / "o", tmp_path / "c") + extra)
    assert r.exit_code == 2
    assert word in r.output and not (tmp_path / "o").exists()


# -- the real maps --------------------------------------------------------------------------------

def test_best_k_terms_is_exact_for_a_sparse_image():
    rng = np.random.default_rng(2)
    x, k = make_image("dct", 32, 20, rng)
    assert best_k_terms(x, psnr_db=80.0) <= 20


def test_real_maps_compressibility(shared_data):
    from afmscan.bench.phase_real import map_compressibility
    from afmscan.io.level import level
    from afmscan.io.read import read_specimen
    from afmscan.recon.operators import dct2, idct2

    path = shared_data / "afm" / "grid_topo_fwd_m.npy"
    if not path.exists():
        pytest.skip("grid_topo_fwd_m.npy absent")
    r = map_compressibility(path, 30.0)
    z = level(np.asarray(read_specimen(path).z_m, float))
    c = dct2(z)
    order = np.argsort(np.abs(c).ravel())[::-1]

    def psnr(k):
        ck = np.zeros(c.size)
        ck[order[:k]] = c.ravel()[order[:k]]
        err = idct2(ck.reshape(c.shape)) - z
        return 20 * np.log10(np.ptp(z) / np.sqrt(np.mean(err ** 2)))

    assert psnr(r["k"]) >= 30.0 > psnr(r["k"] - 1)
    assert r["eps"] == pytest.approx(r["k"] / z.size)
    assert statistical_dimension(r["eps"]) == pytest.approx(r["delta_dt"])


def test_cache_key_ignores_docstrings_but_not_code(tmp_path):
    from afmscan._shared.cache import source_digest

    def code_digest(*paths):            # how the phase bench's column key hashes its code
        return source_digest(*paths, docstrings=False)

    a, b, c = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text('"""Module."""\n\n\ndef f(x):\n    """Doc."""\n    return x + 1  # note\n')
    b.write_text("def f(x):\n    return x + 1\n")
    c.write_text("def f(x):\n    return x + 2\n")
    assert code_digest(a) == code_digest(b) != code_digest(c)


def test_results_are_strict_json():
    from afmscan.bench.phase_bench import _finite

    out = _finite({"a": [1.0, float("inf"), {"b": float("nan")}], "c": (2, -float("inf"))})
    assert out == {"a": [1.0, None, {"b": None}], "c": [2, None]}
    json.dumps(out, allow_nan=False)
