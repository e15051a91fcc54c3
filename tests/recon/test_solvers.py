import numpy as np
import pytest

from afmscan.plan import mupaths, random_pixels
from afmscan.recon import (METHODS, bp_dct, bp_tv, estimate_noise, image_metrics, reconstruct,
                           tv_reconstruct)
from afmscan.recon.operators import idct2


def _smooth(n=48, seed=0):
    rng = np.random.default_rng(seed)
    rr, cc = np.mgrid[0:n, 0:n] / n
    z = 5e-9 * np.sin(2 * np.pi * (rr + 0.5 * cc)) + 2e-9 * (np.hypot(rr - 0.5, cc - 0.4) < 0.2)
    return z + 1e-7 + 1e-11 * rng.standard_normal((n, n))


def _sparse(n=64, k=20, seed=1, band=None):
    """k random DCT coefficients (within the first ``band`` x ``band`` frequencies)."""
    rng = np.random.default_rng(seed)
    b = band or n
    c = np.zeros((n, n))
    sub = np.zeros((b, b))
    sub.flat[rng.choice(b * b, k, replace=False)] = rng.standard_normal(k) * 1e-9
    c[:b, :b] = sub
    c[0, 0] = 3e-9
    return idct2(c)


@pytest.mark.parametrize("method", list(METHODS))
def test_full_sampling_returns_the_image(method):
    z = _smooth(24)
    rr, cc = np.mgrid[0:24, 0:24]
    out = reconstruct(z.ravel(), rr.ravel(), cc.ravel(), z.shape, method=method)
    assert out.dtype == np.float64 and np.array_equal(out, z)


@pytest.mark.parametrize("weights", ["uniform", "frequency"])
def test_dct_sparse_image_recovered_from_random_30_percent(weights):
    x = _sparse()
    m = random_pixels(x.shape, 0.3, seed=0)
    r, c = np.nonzero(m)
    est = bp_dct(x[m], r, c, x.shape, weights=weights, lam=1e-6, n_iter=800, tol=1e-8,
                 dtype=np.float64)
    assert np.linalg.norm(est - x) / np.linalg.norm(x - x.mean()) < 1e-5
    # with the default λ (noise estimate, floored at 1e-3 of the range) the error is of
    # the order of λ on a smooth sparse image (the noise estimate reads fine texture as noise)
    x = _sparse(band=12)
    est = bp_dct(x[m], r, c, x.shape, weights=weights)
    assert np.linalg.norm(est - x) / np.linalg.norm(x - x.mean()) < 2e-2


@pytest.mark.parametrize("fn,kw", [(tv_reconstruct, {"mode": "isotropic"}),
                                   (tv_reconstruct, {"mode": "vertical"}),
                                   (bp_tv, {"mode": "vertical"}), (bp_tv, {"mode": "isotropic"})])
def test_tv_output_finite_within_range_and_close(fn, kw):
    z = _smooth()
    m = random_pixels(z.shape, 0.3, seed=2)
    r, c = np.nonzero(m)
    est = fn(z[m], r, c, z.shape, **kw)
    assert est.shape == z.shape and np.all(np.isfinite(est))
    lo, hi = z[m].min(), z[m].max()
    margin = 0.05 * (hi - lo)
    assert est.min() >= lo - margin and est.max() <= hi + margin
    assert image_metrics(z, est)["rel_error"] < 0.5


def test_admm_converges_to_the_same_answer_whatever_rho():
    z = _smooth(32)
    m = random_pixels(z.shape, 0.3, seed=5)
    r, c = np.nonzero(m)
    a = bp_tv(z[m], r, c, z.shape, n_iter=3000, tol=1e-9, dtype=np.float64)
    b = bp_tv(z[m], r, c, z.shape, n_iter=3000, tol=1e-9, dtype=np.float64, rho=(0.01, 0.02, 0.05))
    assert np.linalg.norm(a - b) / np.linalg.norm(a - a.mean()) < 1e-3


def test_methods_on_mupaths_and_fractional_positions():
    z = _smooth()
    m, seg = mupaths(z.shape, 0.3, 8, seed=0)
    r, c = np.nonzero(m)
    rng = np.random.default_rng(0)
    rf = r + rng.uniform(-0.4, 0.4, r.size)             # fractional, rounding back to r
    cf = c + rng.uniform(-0.4, 0.4, c.size)
    rf, cf = np.clip(rf, 0, z.shape[0] - 1), np.clip(cf, 0, z.shape[1] - 1)
    for method in METHODS:
        a = reconstruct(z[m], rf, cf, z.shape, method=method)
        assert np.all(np.isfinite(a))
        if method in ("linear", "biharmonic"):
            continue
        # rounding to the nearest pixel is the old behaviour: the same as integer positions
        near = reconstruct(z[m], rf, cf, z.shape, method=method, operator="nearest")
        assert np.array_equal(near, reconstruct(z[m], r, c, z.shape, method=method,
                                                operator="nearest"))
        assert not np.array_equal(a, near)      # the bilinear operator sees the offsets


def test_duplicates_are_averaged():
    z = _smooth(16)
    rr, cc = np.mgrid[0:16, 0:16]
    r = np.concatenate([rr.ravel(), [3]])
    c = np.concatenate([cc.ravel(), [4]])
    v = np.concatenate([z.ravel(), [z[3, 4] + 2e-9]])
    out = reconstruct(v, r, c, z.shape, method="wbp")
    assert out[3, 4] == pytest.approx(z[3, 4] + 1e-9)


def test_baselines_reproduce_a_plane():
    rr, cc = np.mgrid[0:32, 0:32]
    z = 1e-7 + 2e-10 * rr - 1e-10 * cc
    m = random_pixels(z.shape, 0.2, seed=1)
    m[[0, 0, -1, -1], [0, -1, 0, -1]] = True            # corners: the hull covers the grid
    r, c = np.nonzero(m)
    est = reconstruct(z[m], r, c, z.shape, method="linear")
    assert np.abs(est - z).max() < 1e-9 * np.ptp(z)
    est = reconstruct(z[m], r, c, z.shape, method="biharmonic")   # scikit-image's borders
    assert np.abs(est - z).max() < 0.05 * np.ptp(z)              # are not exactly natural


def test_estimate_noise():
    rng = np.random.default_rng(3)
    z = _smooth(128) + 0.2e-9 * rng.standard_normal((128, 128))
    m, _ = mupaths(z.shape, 0.2, 16, seed=0)
    r, c = np.nonzero(m)
    assert estimate_noise(z[m], r, c, z.shape) == pytest.approx(0.2e-9, rel=0.25)
    assert np.isnan(estimate_noise([1.0, 2.0], [0, 5], [0, 5], (8, 8)))


def test_reconstruct_rejects_bad_input():
    with pytest.raises(ValueError, match="unknown method"):
        reconstruct([1.0], [0], [0], (4, 4), method="magic")
    with pytest.raises(ValueError):
        bp_dct([1.0, 2.0], [0, 1], [0, 1], (4, 4), lam=-1)
    with pytest.raises(ValueError):
        tv_reconstruct([1.0, 2.0], [0, 1], [0, 1], (4, 4), mode="diagonal")
    with pytest.raises(ValueError):
        bp_dct([1.0, 2.0], [0, 1], [0, 1], (4, 4), n_iter=0)


def test_real_image_30_percent(shared_data):
    from afmscan.io import level

    z = level(np.load(shared_data / "afm" / "grid_topo_fwd_m.npy"))[:128, :128]
    m = random_pixels(z.shape, 0.3, seed=0)
    r, c = np.nonzero(m)
    for method in ("wbp", "bp-tv"):
        est = reconstruct(z[m], r, c, z.shape, method=method)
        met = image_metrics(z, est)
        assert met["psnr_db"] > 30 and met["rel_error"] < 0.15
