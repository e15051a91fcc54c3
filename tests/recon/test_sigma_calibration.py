"""The held-out calibration of σ (:mod:`afmscan.recon.sigma_calibration`) against a known truth."""

import numpy as np
import pytest

from afmscan.plan import mupaths
from afmscan.recon.auto import sample_groups
from afmscan.recon.gmrf import gmrf, range_to_kappa, sample_prior
from afmscan.recon.sigma_calibration import (CALIBRATION_EVERY, HOLDOUT_EVERY, TARGET_CENTRES, calibrate_sigma,
                                             coverage_scale)
from afmscan.recon.uncertainty import truth_calibration

#: Draws of the Monte-Carlo check (each a field, its samples and their noise).
N_DRAWS = 6


def _draw(kind, seed, n=96, rho=10.0, frac=0.15, noise=0.1):
    z = sample_prior((n, n), range_to_kappa(rho), 1.0, seed=100 + seed)
    m = mupaths(z.shape, frac, 16, seed=seed)[0] if kind == "mupath" else \
        np.random.default_rng(seed).random(z.shape) < frac
    r, c = np.nonzero(m)
    y = z[m] + noise * float(z.std()) * np.random.default_rng(200 + seed).standard_normal(r.size)
    return z, r, c, y


def _calibrated(z, r, c, y):
    x, info = gmrf(y, r, c, z.shape, return_info=True)
    fit = dict(range_px=info["range_px"], smoothing=info["smoothing"], n_samples=0)
    sd, cal = calibrate_sigma(y, r, c, z.shape, x, info["uncertainty_m"],
                              lambda v, rr, cc: gmrf(v, rr, cc, z.shape, **fit), sigma_n_m=info["sigma_n_m"])
    return x, sd, cal


@pytest.mark.parametrize("kind", ["random", "mupath"])
def test_calibrated_sigma_covers_a_right_model_as_the_rule_aims(kind):
    """Monte-Carlo check on draws of the GMRF's own prior (the model is right, the errors
    Gaussian): the calibration's last factor puts Gaussian errors at the fractions the rule aims
    for (:func:`coverage_scale` of a large Gaussian sample, about 0.66 / 0.95). Over
    :data:`N_DRAWS` draws the mean fraction of the unsampled pixels' true errors within ±1σ and
    ±2σ of the calibrated σ must lie within 3 standard errors of those (the standard error
    from the draws' own spread, plus 0.01 for the grids of the slope weight and the factor). A σ
    off by 15 % moves the ±1σ fraction by about 0.07, far outside."""
    g = np.abs(np.random.default_rng(0).standard_normal(400000))
    cg = coverage_scale(g)
    aim = (float(np.mean(g <= cg)), float(np.mean(g <= 2 * cg)))
    assert abs(aim[0] - TARGET_CENTRES[0][0]) < TARGET_CENTRES[0][1]
    assert abs(aim[1] - TARGET_CENTRES[1][0]) < TARGET_CENTRES[1][1]
    got = []
    for seed in range(N_DRAWS):
        z, r, c, y = _draw(kind, seed)
        x, sd, cal = _calibrated(z, r, c, y)
        assert cal["applied"] and cal["kind"] == ("paths" if kind == "mupath" else "points")
        cov = truth_calibration(z, x, sd, r, c)
        got.append((cov["within_1sigma"], cov["within_2sigma"]))
    got = np.asarray(got)
    mean, se = got.mean(axis=0), got.std(axis=0, ddof=1) / np.sqrt(N_DRAWS)
    for j in range(2):
        assert abs(mean[j] - aim[j]) <= 3.0 * se[j] + 0.01, (kind, j, mean, se, aim, got)


def test_calibration_holds_out_every_calibration_every_th_path():
    """The calibration holds out every :data:`CALIBRATION_EVERY`-th whole path (more than the
    check's :data:`HOLDOUT_EVERY` would), and says so."""
    assert 2 <= CALIBRATION_EVERY < HOLDOUT_EVERY
    z, r, c, y = _draw("mupath", 0)
    _, _, cal = _calibrated(z, r, c, y)
    g = sample_groups(r, c)
    assert cal["every"] == CALIBRATION_EVERY and cal["n_groups"] == g.max() + 1
    assert cal["n_held"] == int(np.sum(g % CALIBRATION_EVERY == CALIBRATION_EVERY - 1))
