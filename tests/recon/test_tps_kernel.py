"""The thin-plate numba kernels (recon/_tps_kernel.py) against their numpy twin and exact matrices."""

import numpy as np
import pytest

from afmscan.recon import _tps_kernel as kn, _tps_numpy as kp
from afmscan.recon.offgrid import sample_operator
from afmscan.recon.thin_plate import (_data_stencil, _energy_bands, _laplacian2_matrix, _prolong_taps,
                                      _stencil_matrix, _thin_plate_matrix)

SHAPES = [(2, 2), (3, 7), (24, 31)]


def _data_term(rng, shape, off_grid):
    """(d, S) of a random bilinear sample set, and its exact sparse matrix A^T A."""
    h, w = shape
    n = max(3, int(0.4 * h * w))
    r = rng.uniform(-0.5, h - 0.5 - 1e-9, n) if off_grid else rng.integers(0, h, n).astype(float)
    c = rng.uniform(-0.5, w - 0.5 - 1e-9, n) if off_grid else rng.integers(0, w, n).astype(float)
    op = sample_operator(rng.standard_normal(n), r, c, shape, "bilinear")
    d, S = _data_stencil(op)
    return d, S, (op._t @ op.matrix).tocsr()


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("off_grid", [False, True])
def test_operators_match_twin_and_matrices(shape, off_grid):
    rng = np.random.default_rng(1)
    h, w = shape
    d, S, ata = _data_term(rng, shape, off_grid)
    assert np.allclose(_stencil_matrix(d, S).toarray(), ata.toarray(), atol=1e-12)
    x = rng.standard_normal(shape)
    b = rng.standard_normal(shape)
    lam = 0.07
    for name, mat in (("laplacian", _laplacian2_matrix(h, w)), ("thin_plate", _thin_plate_matrix(h, w))):
        expect = (ata @ x.ravel() + lam * (mat @ x.ravel())).reshape(shape)
        res = []
        for k in (kn, kp):
            pad, out, res_out = np.empty((h + 4, w + 4)), np.empty(shape), np.empty(shape)
            getattr(k, name + "_apply")(x, d, S, lam, pad, out)
            getattr(k, name + "_residual")(x, d, S, lam, pad, b, res_out)
            res.append((out, res_out))
        for out, res_out in res:
            assert np.allclose(out, expect, atol=1e-11), name
            assert np.allclose(res_out, b - expect, atol=1e-11), name
    # planes are the thin-plate energy's null space
    rr, cc = np.mgrid[0:h, 0:w]
    out = np.empty(shape)
    kn.thin_plate_apply(0.3 * rr - 2.0 * cc + 1.0, np.zeros(shape), np.zeros((3, 3, 0, 0)), 1.0,
                        np.empty((h + 4, w + 4)), out)
    assert np.abs(out).max() < 1e-12


@pytest.mark.parametrize("energy", ["laplacian", "thin-plate"])
@pytest.mark.parametrize("off_grid", [False, True])
def test_band_factor_solves_the_column_blocks(energy, off_grid):
    """band_setup + band_update = x + ω M^{-1} r, M the vertical (column) couplings of K."""
    rng = np.random.default_rng(2)
    shape = (9, 6)
    h, w = shape
    d, S, ata = _data_term(rng, shape, off_grid)
    lam = 0.3
    e = (_laplacian2_matrix(h, w) if energy == "laplacian" else _thin_plate_matrix(h, w)).toarray()
    k_full = ata.toarray() + lam * e
    # M: the couplings of K within each column (pixel (i, j) with (i', j), row-major index i w + j)
    same_col = (np.arange(h * w)[:, None] % w) == (np.arange(h * w)[None, :] % w)
    m = np.where(same_col, k_full, 0.0)
    av0, av1, av2, bv0, bv1 = _energy_bands(h, energy)
    ah0, _, _, bh0, _ = _energy_bands(w, energy)
    s_down = S[2, 1] if S.shape[2] == h else np.zeros((0, 0))
    r = rng.standard_normal(shape)
    x = rng.standard_normal(shape)
    expect = x + 0.6 * np.linalg.solve(m, r.ravel()).reshape(shape)
    outs = []
    for k in (kn, kp):
        band = tuple(np.empty(shape) for _ in range(3))
        k.band_setup(d, s_down, lam, av0, av1, av2, bv0, bv1, ah0, bh0, *band)
        out = np.empty(shape)
        k.band_update(r.copy(), *band, x, 0.6, out)
        outs.append(out)
    for out in outs:
        assert np.allclose(out, expect, atol=1e-10)


def test_accumulate_stencil_matches_the_bilinear_operator():
    rng = np.random.default_rng(3)
    h, w = 7, 9
    n = 40
    r, c = rng.uniform(0, h - 1, n), rng.uniform(0, w - 1, n)
    r[:3] = h - 1                       # samples on the last row / column
    c[3:6] = w - 1
    op = sample_operator(rng.standard_normal(n), r, c, (h, w), "bilinear")
    d_ref, s_ref = _data_stencil(op)
    r0 = np.clip(np.floor(r).astype(np.int64), 0, h - 2)
    c0 = np.clip(np.floor(c).astype(np.int64), 0, w - 2)
    for k in (kn, kp):
        d, S = np.zeros((h, w)), np.zeros((3, 3, h, w))
        k.accumulate_stencil(r0, c0, r - r0, c - c0, d, S)
        assert np.allclose(d, d_ref) and np.allclose(S, s_ref)


def test_cg_helpers_and_transfer_operators():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((24, 31))
    d = rng.random((24, 31))
    res = []
    for k in (kn, kp):
        xx, r, p, kp_ = x.copy(), d.copy() + 0.5, x[::-1].copy(), x * 2
        rr = k.cg_update(xx, r, p, kp_, 0.3)
        k.cg_direction(p, r, 0.2)
        res.append((xx, r, p, rr, k.dot(xx, p)))
    for a, b in zip(*res):
        assert np.allclose(a, b, atol=1e-12)
    for fine, coarse in [((9, 12), (5, 6)), ((16, 16), (8, 8))]:
        pr, pc = _prolong_taps(fine[0], coarse[0]), _prolong_taps(fine[1], coarse[1])
        xc = rng.standard_normal(coarse)
        rf = rng.standard_normal(fine)
        tmp = np.empty((coarse[0], fine[1]))
        pa, pb = np.zeros(fine), np.zeros(fine)
        kn.prolong_add(xc, *pr, *pc, tmp, pa)
        kp.prolong_add(xc, *pr, *pc, tmp, pb)
        assert np.allclose(pa, pb)
        ra, rb = np.empty(coarse), np.empty(coarse)
        kn.restrict(rf, *pr, *pc, tmp, ra)
        kp.restrict(rf, *pr, *pc, tmp, rb)
        assert np.allclose(ra, rb)
        assert np.vdot(pa, rf) == pytest.approx(np.vdot(xc, ra))          # restrict = P^T
