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
