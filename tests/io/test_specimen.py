"""The Specimen dataclass: validation, pixel size, resampling, levelling, saving."""

import dataclasses

import numpy as np
import pytest

from afmscan.io import Specimen, read_specimen, save_specimen, specimen_from_array


def _spec(rows=20, cols=30, w=3e-6, h=2e-6):
    yy, xx = np.mgrid[0:rows, 0:cols]
    return Specimen(1e-9 * np.sin(xx / 3.0) + 1e-10 * yy, w, h, "test", "Height", {"a": 1})


def test_fields_pixel_size_and_immutability():
    s = _spec()
    assert s.z_m.dtype == np.float64 and s.shape == (20, 30)
    assert s.pixel_size_m == pytest.approx((2e-6 / 20, 3e-6 / 30))   # (dy, dx): non-square
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.x_size_m = 1.0
    with pytest.raises(ValueError):
        s.z_m[0, 0] = 1.0          # read-only array
    assert "20 x 30 px" in s.summary()


def test_specimen_from_array_square_pixels_by_default():
    s = specimen_from_array(np.arange(12.0).reshape(3, 4) * 1e-9, 4e-6)
    assert (s.x_size_m, s.y_size_m) == pytest.approx((4e-6, 3e-6))
    s = specimen_from_array(np.arange(12.0).reshape(3, 4) * 1e-9, 4e-6, 4e-6)
    assert s.pixel_size_m == pytest.approx((4e-6 / 3, 1e-6))


@pytest.mark.parametrize("z,w,h,match", [
    (np.zeros((4, 4)), 1e-6, 1e-6, "constant"),
    (np.ones(5), 1e-6, 1e-6, "2-D"),
    (np.ones((1, 5)) * np.arange(5), 1e-6, 1e-6, "at least 2 rows"),
    (np.eye(3), 0.0, 1e-6, "positive"),
    (np.eye(3), 1e-6, float("nan"), "positive"),
    (np.array([[1, np.nan], [0, 1]]), 1e-6, 1e-6, "NaN"),
    (np.eye(3).astype(complex), 1e-6, 1e-6, "real numbers"),
])
def test_constructor_validation(z, w, h, match):
    with pytest.raises(ValueError, match=match):
        Specimen(z, w, h)


def test_resampled_keeps_area_and_interpolates():
    s = _spec(20, 30)
    r = s.resampled((40, 60))
    assert r.shape == (40, 60) and (r.x_size_m, r.y_size_m) == (s.x_size_m, s.y_size_m)
    assert r.pixel_size_m == pytest.approx((s.pixel_size_m[0] / 2, s.pixel_size_m[1] / 2))
    assert r.metadata["resampled_from"] == [20, 30]
    # bilinear: no overshoot beyond the original range
    assert s.z_m.min() - 1e-15 <= r.z_m.min() and r.z_m.max() <= s.z_m.max() + 1e-15
    down = s.resampled((10, 15))
    assert down.shape == (10, 15)
    assert abs(down.z_m.mean() - s.z_m.mean()) < 0.05 * s.z_range_m
    assert s.resampled((20, 30)) is s
    with pytest.raises(ValueError, match="above the limit"):
        s.resampled((5000, 5000))
    with pytest.raises(ValueError, match="at least 2"):
        s.resampled((1, 100))


def test_levelled_removes_tilt_and_row_offsets():
    rng = np.random.default_rng(0)
    rows, cols = 32, 48
    yy, xx = np.mgrid[0:rows, 0:cols]
    feature = 2e-9 * (((xx // 8) + (yy // 8)) % 2)
    raw = feature + 3e-11 * xx + 2e-11 * yy + rng.normal(0, 1e-9, (rows, 1))
    lev = Specimen(raw, 1e-6, 1e-6).levelled()
    assert lev.metadata["levelled"] is True
    assert np.abs(np.median(lev.z_m, axis=1)).max() < 1e-15
    # the chessboard survives: its two levels are ~2 nm apart
    assert abs(np.median(lev.z_m[feature > 0]) - np.median(lev.z_m[feature == 0]) - 2e-9) < 0.3e-9


def test_save_specimen_refuses_overwrite_and_bad_extension(tmp_path):
    s = _spec()
    save_specimen(s, tmp_path / "a.gsf")
    with pytest.raises(ValueError, match="exists"):
        save_specimen(s, tmp_path / "a.gsf")
    save_specimen(s, tmp_path / "a.gsf", overwrite=True)
    with pytest.raises(ValueError, match=r"\.png, \.npy, \.gwy, \.gsf"):
        save_specimen(s, tmp_path / "a.jpg")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gsf"]   # no temporary files left
    assert read_specimen(tmp_path / "a.gsf").shape == (20, 30)
