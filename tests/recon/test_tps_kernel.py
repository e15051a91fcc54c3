"""The thin-plate numba kernels (recon/_tps_kernel.py) against their numpy twin and exact matrices."""

import numpy as np
import pytest

from afmscan.recon import _tps_kernel as kn, _tps_numpy as kp
from afmscan.recon.offgrid import sample_operator
from afmscan.recon.thin_plate import (_accumulate_stencil, _band_setup, _data_stencil, _energy_rows,
                                      _laplacian2_matrix, _prolong_taps, _prolongation,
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
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_residual_matches_twin_and_matrices(shape, off_grid, dtype):
    rng = np.random.default_rng(1)
    h, w = shape
    d, S, ata = _data_term(rng, shape, off_grid)
    assert np.allclose(_stencil_matrix(d, S).toarray(), ata.toarray(), atol=1e-12)
    x = rng.standard_normal(shape)
    b = rng.standard_normal(shape)
    lam = 0.07
    tol = 1e-11 if dtype == np.float64 else 2e-5
    for energy, mat in (("laplacian", _laplacian2_matrix(h, w)), ("thin-plate", _thin_plate_matrix(h, w))):
        kx = (ata @ x.ravel() + lam * (mat @ x.ravel())).reshape(shape)
        ev, eh = _energy_rows(h, energy, dtype), _energy_rows(w, energy, dtype, True)
        args = (x.astype(dtype), d.astype(dtype), S.astype(dtype), dtype(lam), ev, eh)
        for k in (kn, kp):
            pad, out = np.zeros((h + 4, w + 4), dtype), np.empty(shape, dtype)
            k.residual(*args, pad, b.astype(dtype), dtype(1.0), out)
            assert np.allclose(out, b - kx, atol=tol * 100), (energy, k.__name__)
            k.residual(*args, pad, b.astype(dtype), dtype(0.0), out)
            assert np.allclose(out, -kx, atol=tol * 100), (energy, k.__name__)
    # planes are the thin-plate energy's null space
    rr, cc = np.mgrid[0:h, 0:w]
    out = np.empty(shape)
    plane = 0.3 * rr - 2.0 * cc + 1.0
    kn.residual(plane, np.zeros(shape), np.zeros((3, 3, 0, 0)), 1.0, _energy_rows(h, "thin-plate", np.float64),
                _energy_rows(w, "thin-plate", np.float64, True), np.zeros((h + 4, w + 4)), plane, 0.0, out)
    assert np.abs(out).max() < 1e-12


@pytest.mark.parametrize("energy", ["laplacian", "thin-plate"])
@pytest.mark.parametrize("off_grid", [False, True])
def test_band_factor_solves_the_column_blocks(energy, off_grid):
    """_band_setup + band_update = x + ω M^{-1} r, M the vertical (column) couplings of K."""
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
    band = _band_setup(d, S[2, 1] if S.shape[2] == h else None, lam, _energy_rows(h, energy, np.float64),
                       _energy_rows(w, energy, np.float64, True), np.float64)
    r = rng.standard_normal(shape)
    x = rng.standard_normal(shape)
    expect = x + 0.6 * np.linalg.solve(m, r.ravel()).reshape(shape)
    for k in (kn, kp):
        out = np.empty(shape)
        r_pad = np.zeros((h + 2, w))
        r_pad[:h] = r
        k.band_update(r_pad, *band, x, 0.6, out)
        assert np.allclose(out, expect, atol=1e-10)
        assert not r_pad[h:].any()                      # the padding rows stay zero
    # the factor itself: the kernel and its twin give the same bits, in any working precision
    for dtype in (np.float64, np.float32):
        args = (d.astype(dtype), (S[2, 1] if S.shape[2] == h else None), lam,
                _energy_rows(h, energy, dtype), _energy_rows(w, energy, dtype, True), dtype)
        for a, b in zip(_band_setup(*args, k=kn), _band_setup(*args, k=kp)):
            assert a.dtype == dtype and np.array_equal(a, b)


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
    d, S = _accumulate_stencil(r0, c0, r - r0, c - c0, (h, w), np.float64)
    assert np.allclose(d, d_ref) and np.allclose(S, s_ref)
    dk, Sk = _accumulate_stencil(r0, c0, r - r0, c - c0, (h, w), np.float64, k=kn)
    assert np.array_equal(dk, d) and np.array_equal(Sk, S)          # the kernel: the twin's bits


def test_prolongation_interpolates_the_coarse_grid():
    rng = np.random.default_rng(4)
    for n_f, n_c in [(9, 5), (16, 8)]:
        p = _prolongation(n_f, n_c, np.float64)
        xc = rng.standard_normal(n_c)
        i0, i1, f = _prolong_taps(n_f, n_c)
        assert np.allclose(p @ xc, (1 - f) * xc[i0] + f * xc[i1])
        assert np.allclose(p @ np.ones(n_c), 1.0)                    # constants are kept


@pytest.mark.parametrize("shape", [(9, 6), (16, 8), (3, 2)])
def test_restriction_and_prolongation_kernels_match_the_sparse_products(shape):
    """The V-cycle's grid transfers: the kernels give scipy's products' bits (twin: those products)."""
    rng = np.random.default_rng(5)
    h, w = shape
    hc, wc = (h + 1) // 2, (w + 1) // 2
    pr, pc = _prolongation(h, hc, np.float32), _prolongation(w, wc, np.float32)
    csr = lambda m: (m.indptr, m.indices, m.data)           # noqa: E731
    r = rng.standard_normal(shape).astype(np.float32)
    ec = rng.standard_normal((hc, wc)).astype(np.float32)
    x0 = rng.standard_normal(shape).astype(np.float32)
    want_rc = (pc.T.tocsr() @ (pr.T.tocsr() @ r).T).T
    want_x = x0 + pr @ (pc @ ec.T).T
    for k in (kn, kp):
        out = np.empty((hc, wc), np.float32)
        k.restrict(*csr(pr.T.tocsr()), *csr(pc.T.tocsr()), r, np.empty((hc, w), np.float32), out)
        assert np.array_equal(out, want_rc), k.__name__
        x = x0.copy()
        k.prolong_add(*csr(pr), *csr(pc), ec, np.empty((hc, w), np.float32), np.empty(w, np.float32), x)
        assert np.array_equal(x, want_x), k.__name__
    assert np.allclose(want_rc, pr.T.toarray() @ r @ pc.toarray(), atol=1e-5)


def test_cg_vector_kernels_match_the_twin_bit_for_bit():
    rng = np.random.default_rng(6)
    shape = (13, 17)
    x, r, p, kpv, z = (rng.standard_normal(shape) for _ in range(5))
    outs = []
    for k in (kn, kp):
        xs, rs, ps = x.copy(), r.copy(), p.copy()
        r_old, r32 = np.empty(shape), np.empty(shape, np.float32)
        k.cg_update(xs, rs, r_old, ps, kpv, 0.37, r32)
        k.cg_direction(ps, z, 0.81)
        outs.append((xs, rs, r_old, ps, r32))
    assert all(np.array_equal(a, b) for a, b in zip(*outs))
    assert np.array_equal(outs[0][2], r) and np.allclose(outs[0][1], r - 0.37 * kpv)
    assert np.allclose(outs[0][0], x + 0.37 * p) and np.allclose(outs[0][3], 0.81 * p + z)
