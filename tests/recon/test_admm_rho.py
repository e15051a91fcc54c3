"""`auto`'s DCT + TV fits use their own ADMM penalties (`auto.ADMM_RHO_SCALE`): the penalties set the
speed, not the answer, so run to convergence both reach the same minimiser."""
import numpy as np

from afmscan.recon import auto, tv
from afmscan.recon.offgrid import sample_operator


def _op():
    rng = np.random.default_rng(0)
    n = 64
    yy, xx = np.mgrid[:n, :n]
    z = (np.sin(xx / 5.0) + (yy > 30)) * 1e-9 + rng.normal(0, 1e-11, (n, n))
    m = rng.random((n, n)) < 0.2
    r, c = np.nonzero(m)
    return sample_operator(z[m], r, c, z.shape, "bilinear"), float(np.ptp(z))


def test_auto_penalties_differ_from_the_solver_default():
    assert auto.ADMM_RHO_SCALE != tv.RHO_SCALE


def test_same_minimiser_with_auto_penalties():
    op, span = _op()
    kw = dict(mode="isotropic", lam_dct_on=True, tol=0)
    a = tv._fit(op, n_iter=2000, **kw)
    b = tv._fit(op, n_iter=2000, rho_scale=auto.ADMM_RHO_SCALE, **kw)
    short = tv._fit(op, n_iter=30, rho_scale=auto.ADMM_RHO_SCALE, **kw)
    # converged: float32 agreement (7.7e-6 of the range measured); 30 iterations are far from it
    assert np.abs(a - b).max() < 1e-4 * span
    assert np.abs(short - b).max() > 10 * np.abs(a - b).max()
