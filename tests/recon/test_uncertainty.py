"""Calibration of an uncertainty map: against a truth (unsampled pixels) and on held-out paths."""

import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.plan import mupaths
from afmscan.recon.auto import sample_groups
from afmscan.recon.api import reconstruct
from afmscan.recon.gmrf import gmrf, range_to_kappa, sample_prior
from afmscan.recon.sigma_calibration import CALIBRATION_EVERY, calibrate_sigma, coverage_scale, holdout_split
from afmscan.recon.uncertainty import (HOLDOUT_EVERY, TARGET_1SIGMA, TARGET_2SIGMA, holdout_calibration,
                                       no_uncertainty, sampled_mask, sigma_source, truth_calibration)


def test_truth_calibration_leaves_out_sampled_pixels_and_the_level():
    rng = np.random.default_rng(0)
    truth = rng.standard_normal((32, 32))
    err = rng.standard_normal((32, 32))
    sd = np.full((32, 32), 1.0)
    m = rng.random((32, 32)) < 0.2
    est = truth + err + 5.0                 # a level offset: removed
    est[m] = truth[m] + 100.0               # huge errors at the sampled pixels: not counted
    r, c = np.nonzero(m)
    cal = truth_calibration(truth, est, sd, r, c)
    e = est - truth
    e = np.abs(e - e.mean())[~m]
    assert cal["n"] == int((~m).sum())
    assert cal["level_removed_m"] == pytest.approx(float(np.mean(est - truth)))
    assert cal["within_1sigma"] == pytest.approx(float(np.mean(e <= 1.0)))
    assert cal["within_2sigma"] == pytest.approx(float(np.mean(e <= 2.0)))
    assert cal["mean_std_m"] == 1.0 and cal["over"] == "unsampled pixels"
    with pytest.raises(InputError, match="every pixel"):
        truth_calibration(truth, est, sd, *np.nonzero(np.ones((32, 32), bool)))


def test_sampled_mask_and_no_uncertainty():
    assert sampled_mask([0.4, 0.6], [1.49, 1.51], (2, 3)).tolist() == [[False, True, False], [False, False, True]]
    assert no_uncertainty("wbp") == {"available": False, "method": "wbp",
                                     "why": "no uncertainty: method wbp gives none (gmrf gives one)"}


def test_holdout_calibration_on_a_draw_from_the_prior():
    """μ-paths on a draw of the GMRF prior (range 16 px) with a noise of 10 % of its std: the
    model is right, so the held-out samples fall within ±1σ / ±2σ of the predictive std as a
    Gaussian's do, within 3 binomial standard errors over the held-out paths' independent
    values (a 26 px path spans about 26 / 16 ranges)."""
    n, rho, length = 256, 16.0, 26
    z = sample_prior((n, n), range_to_kappa(rho), 1.0, seed=3)
    m = mupaths(z.shape, 0.1, length, seed=4)[0]
    r, c = np.nonzero(m)
    y = z[m] + 0.1 * float(z.std()) * np.random.default_rng(4).standard_normal(r.size)
    cal = holdout_calibration(y, r, c, z.shape)
    g = sample_groups(r, c)
    assert cal["kind"] == "paths" and cal["n_groups"] == g.max() + 1 and cal["every"] == HOLDOUT_EVERY
    assert cal["n_held"] == int(np.sum(g % HOLDOUT_EVERY == HOLDOUT_EVERY - 1))
    n_eff = cal["n_groups"] / HOLDOUT_EVERY * length / rho
    for key, p in (("within_1sigma", 0.6827), ("within_2sigma", 0.9545)):
        tol = 3.0 * np.sqrt(p * (1 - p) / n_eff)
        assert abs(cal[key] - p) <= tol, (key, cal[key], p, tol)
    assert 0.0 < cal["sigma_n_m"] and cal["mean_std_m"] > cal["sigma_n_m"]


def test_holdout_calibration_refuses():
    with pytest.raises(InputError, match="every must be"):
        holdout_calibration(np.zeros(20), np.arange(20), np.arange(20), (32, 32), every=1)
    with pytest.raises(InputError, match="too few"):
        holdout_calibration(np.arange(12.0), np.arange(12), np.arange(12), (32, 32))
    assert TARGET_1SIGMA[0] < 0.683 < TARGET_1SIGMA[1]


def test_gmrf_raises_a_smoothing_its_solver_cannot_converge_on():
    """A mean's CG stopped by ``n_iter`` raises the smoothing a decade at a time up to the
    spline's default (and says so); a converged one keeps the smoothing asked for."""
    from afmscan.recon.gmrf import gmrf
    from afmscan.recon.thin_plate import SMOOTHING

    z = sample_prior((64, 64), range_to_kappa(12.0), 1.0, seed=1)
    m = mupaths(z.shape, 0.15, 12, seed=2)[0]
    r, c = np.nonzero(m)
    _, info = gmrf(z[m], r, c, z.shape, range_px=12.0, smoothing=1e-4, n_iter=2, n_samples=2, return_info=True)
    assert info["smoothing"] == pytest.approx(SMOOTHING)
    assert info["fit"]["smoothing_fitted"] == 1e-4 and info["fit"]["smoothing_raised"]
    _, info = gmrf(z[m], r, c, z.shape, range_px=12.0, smoothing=1e-2, n_samples=2, return_info=True)
    assert info["smoothing"] == 1e-2 and "smoothing_raised" not in info["fit"]


def _prior_case(kind, n=128, rho=12.0, frac=0.15, noise=0.1, seed=5):
    z = sample_prior((n, n), range_to_kappa(rho), 1.0, seed=seed)
    m = mupaths(z.shape, frac, 20, seed=seed)[0] if kind == "mupath" else \
        np.random.default_rng(seed).random(z.shape) < frac
    r, c = np.nonzero(m)
    y = z[m] + noise * float(z.std()) * np.random.default_rng(seed + 1).standard_normal(r.size)
    return z, m, r, c, y


def test_holdout_split_paths_and_points():
    rows = np.repeat(np.arange(40) * 2.0, 6)
    cols = np.tile(np.arange(6.0), 40)
    held, kind, n = holdout_split(rows, cols, 8)
    g = sample_groups(rows, cols)
    assert kind == "paths" and n == 40 and np.array_equal(held, g % 8 == 7)
    held, kind, n = holdout_split(np.arange(50.0), np.arange(50.0), 8)      # one sample per row: points
    assert kind == "points" and n == 50 and np.array_equal(np.nonzero(held)[0], np.arange(7, 50, 8))


@pytest.mark.parametrize("kind", ["random", "mupath"])
def test_sigma_calibration_keeps_a_right_model_and_mends_a_wrong_scale(kind):
    """On a draw from the GMRF's prior the posterior std is right: the calibration's factor is
    the rule's Gaussian one (:func:`coverage_scale` of Gaussian errors) within 3 standard errors
    of a scale estimated from the held-out residuals (``1/√(2 n_eff)``, ``n_eff`` independent
    values: the held-out samples, or for paths their length in ranges). A σ given 3x too small
    (or too large) is brought back to the same scale, and the calibrated σ covers the
    unsampled pixels' true errors within issue 27's bands."""
    z, m, r, c, y = _prior_case(kind)
    x, info = gmrf(y, r, c, z.shape, return_info=True)
    fit = dict(range_px=info["range_px"], smoothing=info["smoothing"], n_samples=0)

    def refit(v, rr, cc):
        return gmrf(v, rr, cc, z.shape, **fit)

    gauss = coverage_scale(np.abs(np.random.default_rng(0).standard_normal(200000)))
    held, hk, n_groups = holdout_split(r, c, CALIBRATION_EVERY)
    n_eff = held.sum() if hk == "points" else held.sum() / info["range_px"]
    tol = 3.0 / np.sqrt(2.0 * n_eff) + 0.02          # + the grids of t and c
    for wrong in (1.0, 1 / 3, 3.0):
        sd, cal = calibrate_sigma(y, r, c, z.shape, x, wrong * info["uncertainty_m"], refit,
                                  sigma_n_m=info["sigma_n_m"])
        assert cal["applied"] and cal["kind"] == ("paths" if kind == "mupath" else "points")
        ratio = float(np.median(sd[~m] / np.sqrt(info["uncertainty_m"][~m] ** 2 + info["sigma_n_m"] ** 2)))
        assert abs(ratio / gauss - 1.0) <= tol, (wrong, ratio, gauss, tol, cal)
        cov = truth_calibration(z, x, sd, r, c)
        assert TARGET_1SIGMA[0] <= cov["within_1sigma"] <= TARGET_1SIGMA[1], cov
        assert TARGET_2SIGMA[0] <= cov["within_2sigma"] <= TARGET_2SIGMA[1], cov
        a = cal["heldout_after"]
        assert TARGET_1SIGMA[0] <= a["within_1sigma"] <= TARGET_1SIGMA[1] and \
            TARGET_2SIGMA[0] <= a["within_2sigma"] <= TARGET_2SIGMA[1], cal


def test_sigma_calibration_adds_the_slope_term_on_a_step():
    """Steps the prior does not have: errors gather at the edges. The calibration puts weight
    on the slope term and covers the unsampled pixels' errors better than the raw std."""
    n = 128
    z = sample_prior((n, n), range_to_kappa(12.0), 1.0, seed=8)
    z = z + 6.0 * float(z.std()) * ((np.arange(n)[None, :] // 32) % 2)          # 4 terraces
    m = np.random.default_rng(8).random(z.shape) < 0.15
    r, c = np.nonzero(m)
    res = reconstruct(z[m], r, c, z.shape, method="gmrf", return_info=True)
    raw = reconstruct(z[m], r, c, z.shape, method="gmrf", return_info=True, calibrate_sigma=False)
    cal = res.params["uncertainty_calibration"]
    assert cal["applied"] and cal["slope_weight"] > 0
    after = truth_calibration(z, res.image, res.uncertainty_m, r, c)
    before = truth_calibration(z, raw.image, raw.uncertainty_m, r, c)

    def miss(q):
        return max(abs(q["within_1sigma"] - 0.68) / 0.08, abs(q["within_2sigma"] - 0.94) / 0.04)

    assert miss(after) < miss(before), (before, after)


def test_borrowed_uncertainty_for_another_method():
    """tps gets a σ (gmrf's shape, scaled on tps's own held-out residuals); it covers the true
    errors of the tps image within the bands on a prior draw; the report line names it."""
    z, m, r, c, y = _prior_case("random")
    res = reconstruct(y, r, c, z.shape, method="tps", return_info=True, uncertainty=True)
    assert res.method == "tps" and res.uncertainty_m.shape == z.shape
    cal = res.params["uncertainty_calibration"]
    assert cal["applied"] and cal["shape_from"] == "gmrf"
    cov = truth_calibration(z, res.image, res.uncertainty_m, r, c)
    assert TARGET_1SIGMA[0] <= cov["within_1sigma"] <= TARGET_1SIGMA[1], cov
    assert TARGET_2SIGMA[0] <= cov["within_2sigma"] <= TARGET_2SIGMA[1], cov
    assert "held-out residuals" in sigma_source(res)["sigma"] and "tps" in sigma_source(res)["sigma"]
    plain = reconstruct(y, r, c, z.shape, method="tps", return_info=True)
    assert plain.uncertainty_m is None and np.array_equal(plain.image, res.image)
    hc = holdout_calibration(y, r, c, z.shape, method="tps")
    assert hc["kind"] == "points" and 0.0 < hc["within_1sigma"] < hc["within_2sigma"] <= 1.0
