"""Calibration of an uncertainty map: against a truth (unsampled pixels) and on held-out paths."""

import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.plan import mupaths
from afmscan.recon.auto import sample_groups
from afmscan.recon.gmrf import range_to_kappa, sample_prior
from afmscan.recon.uncertainty import (HOLDOUT_EVERY, TARGET_1SIGMA, holdout_calibration, no_uncertainty,
                                       sampled_mask, truth_calibration)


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
    with pytest.raises(InputError, match="gives no uncertainty"):
        holdout_calibration(np.zeros(20), np.arange(20), np.arange(20), (32, 32), method="tps")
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
