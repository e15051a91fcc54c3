"""auto's refit of a DCT winner on random points (issue 27, 512² auto <= 1 s): warm-started from
the held-out path's earliest kept stage with a short continuation (DCT_REFIT_WARM), as accurate as
the cold full continuation; μ-paths keep the cold refit."""

import importlib

import numpy as np
import pytest

from afmscan.plan.patterns import mupaths, random_pixels
from afmscan.recon import auto
from afmscan.recon.auto import DCT_REFIT_WARM, auto_reconstruct

# the module (the package re-exports a function of the same name)
dct_bp = importlib.import_module("afmscan.recon.dct_bp")


def _grating(n=96):
    r, c = np.mgrid[:n, :n]
    return 1e-9 * (np.cos(2 * np.pi * c / 12.0) + 0.5 * np.cos(2 * np.pi * (r + c) / 16.0))


def _refit_calls(monkeypatch):
    calls = []
    fit = dct_bp._fit

    def spy(op, **kw):
        calls.append(kw)
        return fit(op, **kw)
    monkeypatch.setattr(dct_bp, "_fit", spy)
    return calls


def _rmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)))


def test_points_dct_refit_is_warm_and_as_accurate_as_the_cold_one(monkeypatch):
    z = _grating()
    r, c = np.nonzero(random_pixels(z.shape, 0.15, seed=3))
    calls = _refit_calls(monkeypatch)
    warm = auto_reconstruct(z[r, c], r, c, z.shape, candidates=("wbp",))
    assert warm.holdout["kind"] == "points" and warm.method != "tps"
    n_it, n_st, _ = DCT_REFIT_WARM["points"]
    last = calls[-1]
    assert last["x0"] is not None and last["n_iter"] == n_it and last["n_stages"] == n_st
    monkeypatch.setattr(auto, "DCT_REFIT_WARM", {k: None for k in DCT_REFIT_WARM})
    cold = auto_reconstruct(z[r, c], r, c, z.shape, candidates=("wbp",))
    assert calls[-1].get("x0") is None
    assert (cold.method, cold.params) == (warm.method, warm.params)
    # the warm refit's error against the truth within 5 % of the cold one's
    assert _rmse(warm.image, z) <= 1.05 * _rmse(cold.image, z)


def test_mupath_dct_refit_stays_cold(monkeypatch):
    z = _grating()
    mask = mupaths(z.shape, 0.2, 10, seed=2)[0]
    r, c = np.nonzero(mask)
    calls = _refit_calls(monkeypatch)
    res = auto_reconstruct(z[r, c], r, c, z.shape, candidates=("wbp",))
    assert res.holdout["kind"] == "paths"
    if res.method == "tps":
        pytest.skip("the spline won: no DCT refit to check")
    assert calls[-1].get("x0") is None and calls[-1]["n_stages"] == 8
