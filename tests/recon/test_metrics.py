import numpy as np
import pytest

from afmscan.recon import image_metrics


def _ref(n=32):
    rr, cc = np.mgrid[0:n, 0:n]
    return 1e-7 + 1e-9 * np.sin(rr / 3.0) * np.cos(cc / 5.0)


def test_identical_and_offset_images():
    z = _ref()
    m = image_metrics(z, z)
    assert m["psnr_db"] == float("inf") and m["ssim"] == pytest.approx(1.0) and m["rel_error"] == 0
    # heights have no absolute zero: an offset does not change PSNR/SSIM, but counts in rel_error
    m = image_metrics(z, z + 5e-9)
    assert m["psnr_db"] == float("inf") and m["ssim"] == pytest.approx(1.0)
    r = z - z.mean()
    assert m["rel_error"] == pytest.approx(5e-9 * np.sqrt(z.size) / np.linalg.norm(r))


def test_known_psnr_and_rel_error():
    z = _ref()
    r = z - z.mean()
    e = np.where((np.indices(z.shape).sum(0) % 2) == 0, 1.0, -1.0) * 1e-11   # zero-mean error
    m = image_metrics(z, z + e)
    data_range = r.max() - r.min()
    assert m["psnr_db"] == pytest.approx(10 * np.log10(data_range ** 2 / 1e-22), rel=1e-9)
    assert m["rel_error"] == pytest.approx(np.linalg.norm(e) / np.linalg.norm(r), rel=1e-9)
    assert 0 < m["ssim"] < 1
    # the data range is the reference's: scaling the estimate's contrast is penalised
    assert image_metrics(z, z.mean() + 0.5 * r)["psnr_db"] < m["psnr_db"]


def test_metric_argument_checks():
    z = _ref()
    with pytest.raises(ValueError):
        image_metrics(z, z[:-1])
    with pytest.raises(ValueError):
        image_metrics(np.ones((16, 16)), z[:16, :16])
    with pytest.raises(ValueError):
        image_metrics(z[:5, :5], z[:5, :5])
    bad = z.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError):
        image_metrics(z, bad)


def test_psnr_and_ssim_are_scikit_images():
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    from afmscan.recon.metrics import image_metrics

    rng = np.random.default_rng(7)
    for shape in ((64, 64), (37, 90), (7, 7)):
        ref = np.cumsum(rng.standard_normal(shape), axis=1) * 1e-9
        est = ref + rng.standard_normal(shape) * 3e-10
        r, e = ref - ref.mean(), est - est.mean()
        dr = r.max() - r.min()
        m = image_metrics(ref, est)
        assert m["psnr_db"] == peak_signal_noise_ratio(r, e, data_range=dr)
        assert m["ssim"] == structural_similarity(r, e, data_range=dr)
