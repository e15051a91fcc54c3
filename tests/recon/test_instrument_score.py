"""Scoring as the instrument's authors scored (afmscan.recon.instrument_score)."""

import doctest

import numpy as np
import pytest

import afmscan.recon.instrument_score as isc
from afmscan._shared.errors import InputError
from afmscan.recon.instrument_score import align_integer, instrument_psnr_ssim, rof_filter, score_as_instrument
from afmscan.sim.specimens import cs20ng_specimen


def test_doctests():
    assert doctest.testmod(isc, optionflags=doctest.NORMALIZE_WHITESPACE).failed == 0


def _grating(seed=0, shape=(160, 160), size=1.5e-6):
    return cs20ng_specimen(shape, size, seed=seed).z_m


@pytest.mark.parametrize("shift", [(0, 0), (3, -2), (-7, 5), (10, 10)])
def test_shifted_copy_aligns_to_the_exact_shift(shift):
    rng = np.random.default_rng(1)
    z = _grating(1)
    moved = np.roll(z, shift, (0, 1)) + rng.normal(0, 0.5e-9, z.shape)
    found, a, b = align_integer(z, moved, 12)
    assert found == shift
    assert a.shape == b.shape == (160 - abs(shift[0]), 160 - abs(shift[1]))
    np.testing.assert_allclose(a, b, atol=3e-9)


def test_aligned_scores_higher_than_unaligned():
    rng = np.random.default_rng(2)
    z = _grating(2)
    moved = np.roll(z, (4, -3), (0, 1)) + rng.normal(0, 0.5e-9, z.shape)
    al = instrument_psnr_ssim(z, moved, crop_px=10)
    un = instrument_psnr_ssim(z, moved, crop_px=10, align=False)
    assert al["shift_px"] == [4, -3] and un["shift_px"] == [0, 0]
    assert al["psnr_db"] > un["psnr_db"] + 10 and al["ssim"] > un["ssim"] + 0.2


def test_crop_and_peak_conventions_by_hand():
    rng = np.random.default_rng(3)
    ref = rng.normal(0, 5e-9, (60, 70))
    img = ref + rng.normal(0, 1e-9, ref.shape) + 7e-9          # an offset does not count
    img[0, 0] = 1e-6                                           # outside the crop: ignored
    r = instrument_psnr_ssim(ref, img, crop_px=5, align=False)
    a, b = ref[5:55, 5:65], img[5:55, 5:65]
    a, b = a - a.mean(), b - b.mean()
    peak = max(a.max(), b.max()) - min(a.min(), b.min())      # over both images
    assert r["compared_shape"] == [50, 60] and r["crop_px"] == 5
    assert r["data_range_m"] == pytest.approx(peak, rel=1e-12)
    assert r["psnr_db"] == pytest.approx(10 * np.log10(peak ** 2 / np.mean((a - b) ** 2)), rel=1e-12)
    # MATLAB ssim: Gaussian 11x11 window sigma 1.5, population covariance, K = 0.01, 0.03
    from scipy.ndimage import gaussian_filter

    def f(x):
        return gaussian_filter(x, 1.5, truncate=3.5)
    ua, ub = f(a), f(b)
    va, vb, cab = f(a * a) - ua ** 2, f(b * b) - ub ** 2, f(a * b) - ua * ub
    c1, c2 = (0.01 * peak) ** 2, (0.03 * peak) ** 2
    smap = (2 * ua * ub + c1) * (2 * cab + c2) / ((ua ** 2 + ub ** 2 + c1) * (va + vb + c2))
    assert r["ssim"] == pytest.approx(smap[5:-5, 5:-5].mean(), rel=1e-9)


def test_rof_reduces_noise_on_piecewise_constant_image():
    rng = np.random.default_rng(4)
    clean = np.zeros((96, 96))
    clean[20:60, 10:50] = -20e-9
    clean[50:90, 60:90] = -10e-9
    noisy = clean + rng.normal(0, 1e-9, clean.shape)
    out = rof_filter(noisy, 1.5e-9)
    assert np.sqrt(np.mean((out - clean) ** 2)) < 0.35 * np.sqrt(np.mean((noisy - clean) ** 2))
    # the steps survive: the levels keep their depth within 0.5 nm
    assert out[30:50, 20:40].mean() == pytest.approx(-20e-9, abs=0.5e-9)
    # metres in, metres out: scaling the image and the weight scales the result
    np.testing.assert_allclose(rof_filter(noisy * 1e3, 1.5e-6), out * 1e3, rtol=1e-6, atol=1e-12)


def test_score_as_instrument_chain_and_steps():
    rng = np.random.default_rng(5)
    z = _grating(5)
    raster = z + rng.normal(0, 3e-9, (160, 1)) + np.arange(160)[None, :] * rng.normal(0, 0.05e-9, (160, 1))
    image = np.roll(z, (2, 1), (0, 1)) + rng.normal(0, 1e-9, z.shape)
    full = score_as_instrument(raster, image, rof_weight_m=1e-9, crop_px=15, max_shift_px=8)
    bare = score_as_instrument(raster, image, level_reference=False, crop_px=15, max_shift_px=8)
    assert full["steps"] == {"level_reference": True, "rof": True, "crop": True, "align": True}
    assert bare["steps"]["level_reference"] is False and bare["flat_columns"] is None
    assert full["shift_px"] == [2, 1] and full["compared_shape"] == [128, 129]
    assert full["psnr_db"] > bare["psnr_db"] + 3


def test_bad_input():
    z = np.zeros((40, 40))
    with pytest.raises(InputError, match="same shape"):
        instrument_psnr_ssim(z, np.zeros((40, 41)))
    with pytest.raises(InputError, match="crop_px"):
        instrument_psnr_ssim(z, z, crop_px=15)
    with pytest.raises(InputError, match="max_shift_px"):
        align_integer(z, z, 20)
    with pytest.raises(InputError, match="weight_m"):
        rof_filter(z, 0)
    with pytest.raises(InputError, match="constant"):
        instrument_psnr_ssim(z, z, crop_px=2, align=False)


def test_the_ncc_is_scikit_images_match_template():
    """afmscan's own NCC (no skimage.feature import in the job) equals match_template's on the
    placements it computes, to FFT round-off (~1e4 terms of O(1): well below 1e-9)."""
    from skimage.feature import match_template

    from afmscan.recon.instrument_score import _ncc_shifts

    rng = np.random.default_rng(4)
    ref = rng.normal(size=(90, 70))
    t = (np.roll(ref, (2, -3), (0, 1)) + 0.2 * rng.normal(size=ref.shape))[10:-10, 10:-10]
    np.testing.assert_allclose(_ncc_shifts(ref, t, 21), match_template(ref, t), rtol=0, atol=1e-9)


def test_the_rof_is_scikit_images_denoise_tv_chambolle():
    """afmscan's own Chambolle iteration (no skimage.restoration import in the job) gives
    scikit-image's result: the same operations in the same order, so float round-off only."""
    from skimage.restoration import denoise_tv_chambolle

    from afmscan.recon.instrument_score import _tv_chambolle

    rng = np.random.default_rng(5)
    u = np.zeros((60, 50))
    u[10:40, 15:35] = 1.0
    u += 0.1 * rng.normal(size=u.shape)
    for w in (0.02, 0.1, 0.5):
        np.testing.assert_allclose(_tv_chambolle(u, w, max_iter=500), denoise_tv_chambolle(u, weight=w, max_num_iter=500),
                                   rtol=0, atol=1e-12)


def test_the_ssim_is_scikit_images_gaussian_ssim():
    from skimage.metrics import structural_similarity

    from afmscan.recon.instrument_score import _ssim_gaussian

    rng = np.random.default_rng(6)
    a = rng.normal(size=(70, 60))
    b = a + 0.5 * rng.normal(size=a.shape)
    want = structural_similarity(a, b, data_range=7.0, gaussian_weights=True, sigma=1.5, use_sample_covariance=False)
    assert abs(_ssim_gaussian(a, b, 7.0) - want) < 1e-12
