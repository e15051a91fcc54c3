import numpy as np
import pytest

from afmscan.plan import mask_to_indices, mupaths, random_pixels


@pytest.mark.parametrize("shape,fraction", [((64, 64), 0.1), ((50, 70), 0.3), ((8, 8), 1.0)])
def test_random_pixels_fraction_bounds_seed(shape, fraction):
    m = random_pixels(shape, fraction, seed=3)
    assert m.shape == shape and m.dtype == bool
    assert m.sum() == round(fraction * shape[0] * shape[1])
    assert np.array_equal(m, random_pixels(shape, fraction, seed=3))
    assert not np.array_equal(m, random_pixels(shape, fraction, seed=4)) or fraction == 1.0
    r, c = mask_to_indices(m)
    assert len(set(zip(r.tolist(), c.tolist()))) == r.size      # unique
    assert r.min() >= 0 and r.max() < shape[0] and c.min() >= 0 and c.max() < shape[1]


@pytest.mark.parametrize("shape,fraction,L", [((256, 256), 0.1, 26), ((512, 512), 0.15, 51),
                                              ((64, 80), 0.3, 8), ((32, 32), 0.9, 4)])
def test_mupaths_segments(shape, fraction, L):
    m, seg = mupaths(shape, fraction, L, seed=1)
    h, w = shape
    assert seg.shape[1] == 3 and np.all(seg[:, 2] == L)
    assert np.all((seg[:, 0] >= 0) & (seg[:, 0] < h))
    assert np.all((seg[:, 1] >= 0) & (seg[:, 1] + L <= w))
    # no overlaps: the mask counts every segment pixel exactly once
    cover = np.zeros(shape, int)
    for r, c0, n in seg:
        cover[r, c0:c0 + n] += 1
    assert cover.max() == 1 and np.array_equal(cover.astype(bool), m)
    assert abs(m.mean() - fraction) <= L / (2 * h * w) + 1e-12
    m2, seg2 = mupaths(shape, fraction, L, seed=1)
    assert np.array_equal(m, m2) and np.array_equal(seg, seg2)
    assert not np.array_equal(m, mupaths(shape, fraction, L, seed=2)[0])
    # sorted by row then column
    assert np.all(np.diff(seg[:, 0] * w + seg[:, 1]) > 0)


def test_pattern_argument_checks():
    for bad in (0, -0.1, 1.5, float("nan"), "x"):
        with pytest.raises(ValueError):
            random_pixels((16, 16), bad, 0)
        with pytest.raises(ValueError):
            mupaths((16, 16), bad, 4, 0)
    for shape in ((0, 5), (5,), (4.5, 4), "ab"):
        with pytest.raises(ValueError):
            random_pixels(shape, 0.5, 0)
    with pytest.raises(ValueError):
        mupaths((16, 16), 0.5, 17, 0)            # longer than a row
    with pytest.raises(ValueError):
        mupaths((16, 16), 0.5, 2.5, 0)           # not an integer
    with pytest.raises(ValueError):
        mupaths((16, 10), 0.95, 4, 0)            # two 4-px paths per 10-px row: at most 80 %
    m, _ = mupaths((16, 10), 0.8, 4, 0)
    assert m.mean() == pytest.approx(0.8)


def test_mupaths_spread_over_rows():
    m, seg = mupaths((256, 256), 0.1, 26, seed=0)
    rows = np.unique(seg[:, 0])
    assert rows.size > 0.5 * len(seg)                # random rows, not packed into a few
