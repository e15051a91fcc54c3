"""Portable numerics: a stage model whose arrays differ in their last bits (as another CPU's or BLAS
code path's do) gives the same design, the same certificate, the same printed image report, and
hits every cache made with the original.

The perturbation is a relative 1e-12 on every entry of A, B and C of both axes: about 1e4 times
the last-bit differences seen between the machines here (~1e-16), so passing it leaves a wide
margin.
"""

import dataclasses

import numpy as np
import pytest

from afmscan.control import MPCConfig, design_controller
from afmscan.stage.model import StageModel

REL = 1e-12


def _perturbed_model(model, rel=REL, seed=11):
    rng = np.random.default_rng(seed)
    f = lambda M: M * (1 + rel * rng.standard_normal(M.shape))  # noqa: E731
    axes = tuple(dataclasses.replace(a, A=f(a.A), B=f(a.B), C=f(a.C)) for a in model.axes)
    return StageModel(axes, model.du_max_V, model.u_max_V, model.sensor_m_per_V)


@pytest.fixture(scope="module")
def models(stage_model):
    other = _perturbed_model(stage_model)
    assert not np.array_equal(other.A, stage_model.A)
    return stage_model, other


def test_the_keys_do_not_see_the_last_bits(models):
    from afmscan.imaging.compare import case_key_extra
    from afmscan.io.specimen import specimen_from_array
    from afmscan.stage.truth import truth_plant

    a, b = models
    assert a.fingerprint() == b.fingerprint()
    assert [x.fingerprint() for x in a.axes] == [x.fingerprint() for x in b.axes]
    assert a.fingerprint_with(truth_plant(a)) == b.fingerprint_with(truth_plant(b))
    spec = specimen_from_array(np.random.default_rng(0).normal(size=(16, 16)) * 1e-9, 1e-6)
    assert case_key_extra(spec, a, truth_plant(a), MPCConfig()) == case_key_extra(spec, b, truth_plant(b), MPCConfig())
    # and they do see a real change of the model
    c = _perturbed_model(a, rel=1e-3)
    assert c.fingerprint() != a.fingerprint()


def test_the_design_is_unchanged_and_solves_nothing(models, monkeypatch, tmp_path):
    import afmscan.control.inverse_optimal as io_mod
    from afmscan.control import mpc
    from afmscan.studies.fgm_bounds import certified_iterations_for_error

    monkeypatch.setenv("AFMSCAN_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(io_mod, "design_axis", None)          # solving an SDP would fail
    a, b = models
    for name in ("default", "paper-contrast"):
        mpc._INVERSE_Q_CACHE.clear()
        ca = design_controller(a, MPCConfig.named(name))
        mpc._INVERSE_Q_CACHE.clear()
        cb = design_controller(b, MPCConfig.named(name))
        for xa, xb in zip(ca.axes, cb.axes):
            np.testing.assert_array_equal(xa.Q, xb.Q)                      # the same shipped weights
            # the rest moves with the arrays: 1e-12 times a growth of at most 1e4 (the measured
            # sensitivity of these models' poles), far inside any printed digit
            np.testing.assert_allclose(xb.H, xa.H, rtol=1e-8, atol=1e-8 * np.abs(xa.H).max())
        assert abs(cb.kappa - ca.kappa) <= 1e-8 * ca.kappa
        n = 2 * ca.config.horizon
        assert certified_iterations_for_error(ca.kappa, n) == certified_iterations_for_error(cb.kappa, n)
    mpc._INVERSE_Q_CACHE.clear()


def test_the_inverse_optimal_cache_still_hits(models, monkeypatch, tmp_path):
    """A model the seed does not cover (an axis under another name) is solved once; the entry then
    serves its perturbed copy (valid by check_weights) without solving again."""
    import afmscan.control.inverse_optimal as io_mod
    from afmscan.control import mpc

    monkeypatch.setenv("AFMSCAN_CACHE_DIR", str(tmp_path))
    a, b = models
    xa = dataclasses.replace(a.axes[0], name="u")
    xb = dataclasses.replace(b.axes[0], name="u")
    mpc._INVERSE_Q_CACHE.clear()
    q1 = mpc._inverse_optimal_Q(xa)
    assert len(list((tmp_path / "inverse-optimal").iterdir())) == 1
    mpc._INVERSE_Q_CACHE.clear()
    monkeypatch.setattr(io_mod, "design_axis", None)
    np.testing.assert_array_equal(mpc._inverse_optimal_Q(xb), q1)
    mpc._INVERSE_Q_CACHE.clear()


def test_the_seeded_image_report_is_unchanged_to_its_printed_digits(models):
    """The headline numbers of a seeded run (times to 0.01 s, PSNR to 0.01 dB, SSIM to 0.001, as the
    summary prints them) agree within half a printed digit."""
    from afmscan.imaging import image_specimen
    from afmscan.sim.specimens import cs20ng_grating

    a, b = models
    spec = cs20ng_grating((96, 96), 1e-6, pitch_m=250e-9, feature_m=125e-9)
    ra = image_specimen(spec, pattern="mupath", fraction=0.15, seed=3, model=a).report
    rb = image_specimen(spec, pattern="mupath", fraction=0.15, seed=3, model=b).report
    for k, v in ra["times_s"].items():
        if isinstance(v, float):
            assert abs(v - rb["times_s"][k]) < 0.005, k
    for part in ("reconstruction", "equal_time_raster"):
        assert abs(ra[part]["psnr_db"] - rb[part]["psnr_db"]) < 0.005
        assert abs(ra[part]["ssim"] - rb[part]["ssim"]) < 0.0005
