"""The GMRF likelihood search: banded Cholesky against the sparse LU, the walk downhill
against the full grids."""

import importlib

import types

import numpy as np
import pytest
from scipy import linalg

from afmscan.recon.gmrf import RANGE_STEPS, SMOOTHINGS, gmrf, range_to_kappa, sample_prior
from afmscan.recon.offgrid import sample_operator

G = importlib.import_module("afmscan.recon.gmrf")


@pytest.mark.parametrize("shape", [(40, 40), (23, 61), (61, 23)])
def test_banded_cholesky_matches_the_sparse_lu(shape, monkeypatch):
    """Both factorisations of K give the same -2 log L and σ̂² (the LU is the fallback)."""
    rng = np.random.default_rng(3)
    n = shape[0] * shape[1] // 10
    op = sample_operator(rng.standard_normal(n), rng.uniform(-0.5, shape[0] - 0.5, n),
                         rng.uniform(-0.5, shape[1] - 0.5, n), shape)
    banded = [G._neg_loglik(op, kappa, lam) for kappa, lam in ((0.3, 1e-3), (0.05, 0.1))]

    def fail(*args, **kwargs):
        raise linalg.LinAlgError("forced")

    monkeypatch.setattr(G.linalg, "cholesky_banded", fail)
    lu = [G._neg_loglik(op, kappa, lam) for kappa, lam in ((0.3, 1e-3), (0.05, 0.1))]
    for (v1, s1), (v2, s2) in zip(banded, lu):
        assert v1 == pytest.approx(v2, rel=1e-10)
        assert s1 == pytest.approx(s2, rel=1e-10)


@pytest.mark.parametrize("kind", ["random", "mupaths"])
def test_the_walk_picks_the_full_grids_minimum(kind):
    """On a prior draw the walk's range and smoothing are the argmins of the full grids (the
    search before the walk), each refined the same way."""
    from afmscan.plan import mupaths, random_pixels

    shape = (160, 160)
    z = sample_prior(shape, range_to_kappa(16.0), 1.0, seed=2)
    m = random_pixels(shape, 0.1, seed=4) if kind == "random" else mupaths(shape, 0.1, 31, seed=4)[0]
    r, c = np.nonzero(m)
    y = z[r, c] + np.random.default_rng(5).normal(scale=0.1 * z.std(), size=r.size)
    _, info = gmrf(y, r, c, shape, n_samples=2, return_info=True)
    op = sample_operator(y, r, c, shape)
    yy = (op.values - op.values.mean()) / np.ptp(op.values)
    op_w = G._window(op, yy, G.ML_PIXELS, G.ML_MARGIN_PX)
    d_w = op.n / (shape[0] * shape[1])
    spacing = np.sqrt(shape[0] * shape[1] / op.n)

    def nll(rho, s):
        return G._neg_loglik(op_w, range_to_kappa(rho), s * d_w)[0]

    rho = min([spacing * g for g in RANGE_STEPS], key=lambda v: nll(v, G.SMOOTHING))
    s = min(SMOOTHINGS, key=lambda v: nll(rho, v))
    rho = min([rho / np.sqrt(2.0), rho, rho * np.sqrt(2.0)], key=lambda v: nll(v, s))
    s = min([s / np.sqrt(10.0), s, s * np.sqrt(10.0)], key=lambda v: nll(rho, v))
    assert info["range_px"] == pytest.approx(rho, rel=1e-12)
    assert info["smoothing"] == pytest.approx(s, rel=1e-12)
    assert len(info["fit"]["table"]) < len(RANGE_STEPS) + len(SMOOTHINGS) + 3


def test_without_openblas_the_lu_is_used(monkeypatch):
    """No single-threaded BLAS to be had: the likelihood falls back to the LU, same value."""
    rng = np.random.default_rng(1)
    shape = (30, 30)
    op = sample_operator(rng.standard_normal(90), rng.uniform(-0.5, 29.5, 90),
                         rng.uniform(-0.5, 29.5, 90), shape)
    value = G._neg_loglik(op, 0.2, 1e-2)
    monkeypatch.setattr(G, "_BLAS", [types.SimpleNamespace(lib_controllers=[])])
    monkeypatch.setattr(G.linalg, "cholesky_banded", None)      # would fail if called
    assert G._neg_loglik(op, 0.2, 1e-2) == pytest.approx(value, rel=1e-10)
