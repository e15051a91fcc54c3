"""The numba ADMM kernels against their pure-numpy twin."""

import numpy as np
import pytest

from afmscan.recon._admm import admm
from afmscan.recon.operators import frequency_weights


@pytest.mark.parametrize("lam_tv,lam_dct,direction", [(2e-3, 0.0, "both"), (2e-3, 0.0, "vertical"),
                                                      (1e-3, 2e-3, "both"), (1e-3, 2e-3, "vertical"),
                                                      (0.0, 2e-3, "both")])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_numba_matches_numpy(lam_tv, lam_dct, direction, dtype):
    rng = np.random.default_rng(0)
    shape = (24, 31)
    idx = np.sort(rng.choice(shape[0] * shape[1], 200, replace=False))
    y = rng.uniform(-0.5, 0.5, idx.size).astype(dtype)
    w = frequency_weights(shape, "frequency", dtype=dtype)
    kw = dict(lam_tv=lam_tv, lam_dct=lam_dct, w=w, direction=direction, rho=(0.01, 0.03, 0.03),
              n_iter=40, tol=0.0, dtype=dtype)
    a = admm(y, idx, shape, backend="numba", **kw)
    b = admm(y, idx, shape, backend="numpy", **kw)
    assert a.dtype == b.dtype == dtype
    tol = 1e-10 if dtype == np.float64 else 2e-4
    assert np.abs(a - b).max() <= tol * max(1.0, np.abs(b).max())
    with pytest.raises(ValueError):
        admm(y, idx, shape, backend="fortran", **kw)


def test_fista_kernel_matches_numpy_twin():
    from afmscan.recon import _fista_kernel as kn, _fista_numpy as kp

    rng = np.random.default_rng(2)
    for dtype in (np.float64, np.float32):
        g = rng.standard_normal((17, 23)).astype(dtype)
        thr = np.abs(rng.standard_normal((17, 23))).astype(dtype) * 0.5
        outs = []
        for k in (kn, kp):
            c = rng.standard_normal((17, 23)).astype(dtype) if not outs else outs[0][3].copy()
            c0 = c.copy()
            z = np.empty_like(g)
            d2, c2 = k.fista_step(g, c, z, thr, dtype(0.4))
            outs.append((c, z, (d2, c2), c0))
        assert np.allclose(outs[0][0], outs[1][0]) and np.allclose(outs[0][1], outs[1][1], atol=1e-5)
        assert outs[0][2] == pytest.approx(outs[1][2], rel=1e-5)


def test_fista_backends_agree_on_and_off_grid():
    from afmscan.recon import bp_dct

    rng = np.random.default_rng(3)
    rr, cc = np.mgrid[0:32, 0:32]
    z = np.sin(rr / 4.0) * np.cos(cc / 5.0) * 1e-9
    m = rng.random((32, 32)) < 0.3
    r, c = np.nonzero(m)
    for rf, cf in [(r, c), (np.clip(r + 0.3, 0, 31), c)]:
        a = bp_dct(z[m], rf, cf, z.shape, weights="frequency", backend="numba", dtype=np.float64)
        b = bp_dct(z[m], rf, cf, z.shape, weights="frequency", backend="numpy", dtype=np.float64)
        assert np.abs(a - b).max() < 1e-9 * np.ptp(z)
