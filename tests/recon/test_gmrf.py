"""The Matérn (SPDE) GMRF reconstruction: solver, hyper-parameter fit, calibrated uncertainty."""

import numpy as np
import pytest
from scipy import ndimage, sparse
from scipy.sparse.linalg import spsolve
from scipy.special import ndtr

from afmscan._shared.errors import InputError
from afmscan.plan import mupaths, random_pixels
from afmscan.recon import coverage, image_metrics, reconstruct
from afmscan.recon.api import DEFAULT_METHOD, METHODS
from afmscan.recon.gmrf import N_SAMPLES, gmrf, range_to_kappa, sample_prior
from afmscan.recon.offgrid import sample_operator
from afmscan.recon.thin_plate import (_data_stencil, _energy_rows, _laplacian2_matrix, _MGSolver,
                                      _stencil_matrix, matern_energy, thin_plate)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_matern_bands_are_the_squared_shifted_laplacian(backend):
    """The separable bands of (κ² + Δ_N)² applied by the kernel equal the sparse matrix."""
    from afmscan.recon import _tps_kernel, _tps_numpy

    k = _tps_kernel if backend == "numba" else _tps_numpy
    h, w, kappa = 9, 12, 0.7
    x = np.random.default_rng(0).standard_normal((h, w))
    out = np.empty_like(x)
    e = matern_energy(kappa)
    k.residual(x, np.zeros((h, w)), np.zeros((3, 3, 0, 0)), 1.0, _energy_rows(h, e, np.float64),
               _energy_rows(w, e, np.float64, True), np.zeros((h + 4, w + 4)), x, 0.0, out)
    ref = _laplacian2_matrix(h, w, kappa ** 2) @ x.reshape(-1)
    assert np.max(np.abs(-out.reshape(-1) - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_multigrid_solves_the_matern_system():
    """_MGSolver with the Matérn energy (coarse grids at λ/4, 2κ) matches a direct solve."""
    rng = np.random.default_rng(1)
    h, w = 70, 50
    n = 400
    r, c = rng.uniform(-0.5, h - 0.5, n), rng.uniform(-0.5, w - 0.5, n)
    op = sample_operator(rng.standard_normal(n), r, c, (h, w))
    kappa, s = 0.3, 0.05
    solver = _MGSolver(op, s, np.float32, "numba", energy=matern_energy(kappa))
    rhs = op.adjoint(op.values)
    x, its = solver.solve(rhs, 200, 1e-9)
    d, S = _data_stencil(op)
    k = (_stencil_matrix(d, S) + solver.lam * _laplacian2_matrix(h, w, kappa ** 2)).tocsc()
    ref = spsolve(k, rhs.reshape(-1)).reshape(h, w)
    assert its < 60
    # float32 operator inside: ~1e-6 of the solution's scale is the attainable accuracy
    assert np.max(np.abs(x - ref)) <= 1e-4 * np.max(np.abs(ref))
    assert isinstance(k, sparse.csc_matrix)


def test_kappa_to_zero_is_the_laplacian_spline():
    """The thin-plate spline (Laplacian energy, unclipped) is the κ -> 0 limit of the mean."""
    z = sample_prior((64, 64), range_to_kappa(10.0), 1.0, seed=2)
    m = random_pixels(z.shape, 0.15, seed=2)
    r, c = np.nonzero(m)
    x = gmrf(z[m], r, c, z.shape, range_px=1e7, smoothing=0.01, n_samples=2)
    t = thin_plate(z[m], r, c, z.shape, smoothing=0.01, energy="laplacian", clip=False)
    assert np.max(np.abs(x - t)) <= 1e-4 * np.ptp(z)


@pytest.mark.parametrize("shape", [(96, 96), (37, 53), (5, 130)])
def test_dissection_is_a_permutation_and_the_likelihood_exact(shape):
    """The nested-dissection order covers every pixel once; the windowed likelihood equals the
    dense ``log det(σ̂² C) + n`` on a small problem."""
    from afmscan.recon.gmrf import _dissection, _neg_loglik

    p = _dissection(*shape)
    assert np.array_equal(np.sort(p), np.arange(shape[0] * shape[1]))
    if shape[0] * shape[1] > 2000:
        return
    rng = np.random.default_rng(0)
    n = shape[0] * shape[1] // 8
    op = sample_operator(rng.standard_normal(n), rng.uniform(-0.5, shape[0] - 0.5, n),
                         rng.uniform(-0.5, shape[1] - 0.5, n), shape)
    a = op.matrix.toarray()
    for kappa, lam in ((0.3, 1e-3), (0.05, 0.1)):
        q = _laplacian2_matrix(*shape, kappa ** 2).toarray()
        cm = np.eye(op.n) + a @ np.linalg.solve(lam * q, a.T)
        s2 = op.values @ np.linalg.solve(cm, op.values) / op.n
        value, s2_fit = _neg_loglik(op, kappa, lam)
        assert s2_fit == pytest.approx(s2, rel=1e-9)
        assert value + op.n == pytest.approx(np.linalg.slogdet(s2 * cm)[1] + op.n, rel=1e-9)


def _expected_coverage(k, n_samples):
    """P(|e| <= k ŝ) for Gaussian e of std s, ŝ the RMS of n_samples exact draws (chi)."""
    g = np.random.default_rng(0).chisquare(n_samples, 200_000)
    return float(np.mean(2.0 * ndtr(k * np.sqrt(g / n_samples)) - 1.0))


@pytest.mark.parametrize("kind,noise,where,known", [
    ("random", 0.1, "all", False), ("mupaths", 0.1, "all", False),
    ("mupaths", 0.02, "unsampled", False), ("mupaths", 0.02, "all", True)])
def test_calibrated_on_a_draw_from_the_prior(kind, noise, where, known):
    """Known range 16 px, τ = 1 and a noise of ``noise`` times the prior's std: the fitted
    range within a factor 2, the true error inside ±1σ / ±2σ as often as a Gaussian's (with
    the Monte-Carlo error of the std), within 3 binomial standard errors over
    ``N_eff = pixels / range²`` independent values. At 2 % the noise is not identifiable
    (see the module docstring): fitted, only the unsampled pixels are held to it; given
    (``noise_m``), all pixels are."""
    n, rho = 256, 16.0
    z = sample_prior((n, n), range_to_kappa(rho), 1.0, seed=3)
    sigma_n = noise * float(z.std())
    rng = np.random.default_rng(4)
    m = (random_pixels(z.shape, 0.1, seed=4) if kind == "random"
         else mupaths(z.shape, 0.1, 26, seed=4)[0])
    r, c = np.nonzero(m)
    y = z[m] + sigma_n * rng.standard_normal(r.size)
    x, info = gmrf(y, r, c, z.shape, return_info=True, seed=0,
                   noise_m=sigma_n if known else None)
    assert rho / 2 <= info["range_px"] <= 2 * rho, info["range_px"]
    cov = coverage(z, x, info["uncertainty_m"], None if where == "all" else ~m)
    n_eff = cov["n"] / rho ** 2
    print(kind, noise, where, "range", info["range_px"], "sigma_n", info["sigma_n_m"], "true",
          sigma_n, cov)
    if known:
        assert info["sigma_n_m"] == pytest.approx(sigma_n)
    elif noise >= 0.1:
        assert 0.5 * sigma_n <= info["sigma_n_m"] <= 2 * sigma_n
    for k, key in ((1, "within_1sigma"), (2, "within_2sigma")):
        p = _expected_coverage(k, N_SAMPLES)
        tol = 3.0 * np.sqrt(p * (1 - p) / n_eff)
        assert abs(cov[key] - p) <= tol, (key, cov[key], p, tol)


def test_std_small_at_samples_and_grows_with_distance():
    z = sample_prior((128, 128), range_to_kappa(20.0), 1.0, seed=5)
    m, _ = mupaths(z.shape, 0.08, 20, seed=5)
    r, c = np.nonzero(m)
    _, info = gmrf(z[m], r, c, z.shape, return_info=True)
    s = info["uncertainty_m"]
    dist = ndimage.distance_transform_edt(~m)
    bins = [(0, 0.5), (0.5, 2.5), (2.5, 5.5), (5.5, 10.5), (10.5, np.inf)]
    med = [float(np.median(s[(dist >= a) & (dist < b)])) for a, b in bins
           if np.any((dist >= a) & (dist < b))]
    assert len(med) >= 4
    assert all(b > a for a, b in zip(med, med[1:])), med
    assert med[0] < 0.5 * med[-1], med


def test_seeded_and_reported_through_reconstruct():
    z = sample_prior((48, 64), range_to_kappa(8.0), 1.0, seed=6)
    m = random_pixels(z.shape, 0.2, seed=6)
    r, c = np.nonzero(m)
    a, ia = gmrf(z[m], r, c, z.shape, return_info=True, seed=1)
    b, ib = gmrf(z[m], r, c, z.shape, return_info=True, seed=1)
    _, ic = gmrf(z[m], r, c, z.shape, return_info=True, seed=2)
    assert np.array_equal(a, b) and np.array_equal(ia["uncertainty_m"], ib["uncertainty_m"])
    assert not np.array_equal(ia["uncertainty_m"], ic["uncertainty_m"])
    assert ia["uncertainty_rel_mc_error"] == pytest.approx(1 / np.sqrt(2 * N_SAMPLES))
    # the stated Monte-Carlo error is the one seen: two seeds' log std differ by √2 times it
    # (its spread over 3072 correlated pixels known to ~20 %)
    spread = float(np.std(np.log(ia["uncertainty_m"] / ic["uncertainty_m"])))
    assert spread == pytest.approx(np.sqrt(2) * ia["uncertainty_rel_mc_error"], rel=0.25)
    assert "gmrf" in METHODS and DEFAULT_METHOD == "auto"
    raw = reconstruct(z[m], r, c, z.shape, method="gmrf", return_info=True, seed=1, calibrate_sigma=False)
    assert np.array_equal(raw.uncertainty_m, ia["uncertainty_m"]) and "uncertainty_calibration" not in raw.params
    # reconstruct's σ is the held-out calibrated one (recon.sigma_calibration), the mean unchanged
    res = reconstruct(z[m], r, c, z.shape, method="gmrf", return_info=True, seed=1)
    assert res.method == "gmrf" and np.array_equal(res.image, a)
    assert res.params["uncertainty_calibration"]["applied"]
    assert not np.array_equal(res.uncertainty_m, ia["uncertainty_m"])
    assert res.params["range_px"] == ia["range_px"] and res.params["sigma_n_m"] > 0
    assert "uncertainty_m" not in res.summary()["params"]
    assert np.array_equal(reconstruct(z[m], r, c, z.shape, method="gmrf", seed=1), a)


def test_complete_raster_and_bad_options():
    z = sample_prior((16, 16), 0.5, 1.0, seed=7)
    r, c = np.nonzero(np.ones(z.shape, bool))
    x, info = gmrf(z.ravel(), r, c, z.shape, return_info=True)
    assert np.array_equal(x, z) and not info["uncertainty_m"].any()
    for bad in ({"range_px": -1.0}, {"smoothing": 0.0}, {"n_samples": 1}, {"n_samples": 2.5},
                {"noise_m": 0.0}, {"noise_m": float("nan")}):
        with pytest.raises(InputError):
            gmrf(z.ravel()[:50], r[:50], c[:50], z.shape, **bad)
    with pytest.raises(InputError):
        sample_prior((8, 8), 0.0, 1.0)


def test_coverage_counts_and_rejects():
    t = np.zeros((2, 3))
    e = np.array([[0.5, -1.5, 2.5], [0.0, 1.0, -3.0]])
    s = np.ones((2, 3))
    assert coverage(t, e, s) == {"within_1sigma": 0.5, "within_2sigma": 4 / 6, "n": 6}
    mask = np.array([[True, False, False], [True, False, True]])
    assert coverage(t, e, s, mask) == {"within_1sigma": 2 / 3, "within_2sigma": 2 / 3, "n": 3}
    with pytest.raises(InputError):
        coverage(t, e, -s)
    with pytest.raises(InputError):
        coverage(t, e[:1], s)
    with pytest.raises(InputError):
        coverage(t, e, s, np.zeros((2, 3), bool))


@pytest.mark.parametrize("name", ["circles_topo_fwd_m.npy", "gold111_stm_Z_fwd_m.npy"])
def test_real_map_mupaths(shared_data, name):
    """A real map, 10 % μ-paths (26 px: the 51 px of a 512 px scan at 256 px): coverage and
    PSNR printed; asserted: not far below the spline (1 dB) and the biharmonic baseline, and
    the ±2σ band holding most of the errors (real maps are not Gaussian: measured 0.81-0.95
    on six maps, edge-dominated ones the lowest)."""
    from afmscan.io import level

    z = level(np.load(shared_data / "afm" / name).astype(float))
    m, _ = mupaths(z.shape, 0.1, 26, seed=0)
    r, c = np.nonzero(m)
    res = reconstruct(z[m], r, c, z.shape, method="gmrf", return_info=True)
    g = image_metrics(z, res.image)
    b = image_metrics(z, reconstruct(z[m], r, c, z.shape, method="biharmonic"))
    t = image_metrics(z, reconstruct(z[m], r, c, z.shape, method="tps"))
    cov = coverage(z, res.image, res.uncertainty_m)
    cov_u = coverage(z, res.image, res.uncertainty_m, ~m)
    print(f"{name}: gmrf {g['psnr_db']:.2f} dB (biharmonic {b['psnr_db']:.2f}, tps {t['psnr_db']:.2f}),"
          f" coverage {cov}, unsampled {cov_u}, range {res.params['range_px']:.1f} px,"
          f" {res.time_s:.1f} s")
    assert g["psnr_db"] >= t["psnr_db"] - 1.0 and g["psnr_db"] >= b["psnr_db"] - 1.0
    assert cov["within_2sigma"] >= 0.75 and cov["within_1sigma"] >= 0.45
