"""The readers against the real files in ../shared/data (skipped on a fresh clone)."""

import json

import numpy as np
import pytest

from afmscan.io.read import read_specimen


@pytest.mark.parametrize("stem", ["circles", "squares_holes"])
def test_nid_forward_topography_matches_reference(shared_data, stem):
    afm = shared_data / "afm"
    index = json.loads((afm / "index.json").read_text())[f"{stem}_topo_fwd_m.npy"]
    ref = np.load(afm / f"{stem}_topo_fwd_m.npy")
    spec = read_specimen(afm / "nid" / f"{stem}.nid")
    assert spec.channel == "Scan forward/Topography" == index["channel"]
    assert list(spec.shape) == index["shape"]
    assert (spec.x_size_m, spec.y_size_m) == pytest.approx((index["x_range_m"], index["y_range_m"]))
    assert spec.pixel_size_m == pytest.approx(tuple(index["pixel_size_m"]))
    # the reference keeps NSFopen's stored line order (first scanned line first); the reader puts
    # row 0 at the top like Gwyddion, i.e. flips the stored order
    scale = float(np.abs(ref).max())
    np.testing.assert_allclose(spec.z_m, np.flipud(ref).astype(np.float64), rtol=0, atol=scale * 2.0 ** -23)
    back = read_specimen(afm / "nid" / f"{stem}.nid", channel="Scan backward/Topography")
    assert back.shape == spec.shape and not np.array_equal(back.z_m, spec.z_m)


def test_mi_topography(shared_data):
    spec = read_specimen(shared_data / "afm" / "braker" / "may12_WORKS.mi")
    assert spec.channel == "Topography" and spec.shape == (256, 256)
    assert (spec.x_size_m, spec.y_size_m) == pytest.approx((15e-6, 15e-6))
    assert spec.metadata["buffers"] == ["Topography", "Raw Defl", "Sum", "Deflection"]
    # bufferRange 0.125 um full scale: heights within +-125 nm, the deepest pixels clipped there
    assert -125e-9 - 1e-15 <= spec.z_m.min() < -120e-9 and 0 < spec.z_m.max() < 125e-9
    lev = spec.levelled().z_m
    assert 50e-9 < np.percentile(lev, 99) - np.percentile(lev, 2) < 200e-9   # hole grating depth
    with pytest.raises(ValueError, match="'Sum' has unit 'V', not a length"):
        read_specimen(shared_data / "afm" / "braker" / "may12_WORKS.mi", channel="Sum")


def test_rgba_png(shared_data):
    spec = read_specimen(shared_data / "afm" / "braker" / "dnn_dna_gt.png", size_m=2e-6, z_range_m=4e-9)
    assert spec.shape == (258, 258) and spec.metadata["colour"] == "rgb (grey)"
    assert spec.z_m.min() >= 0 and spec.z_m.max() <= 4e-9
    assert (spec.x_size_m, spec.y_size_m) == pytest.approx((2e-6, 2e-6))


def test_shared_npy_references_load(shared_data):
    afm = shared_data / "afm"
    index = json.loads((afm / "index.json").read_text())
    for name, info in index.items():
        dy, dx = info["pixel_size_m"]
        rows, cols = info["shape"]
        spec = read_specimen(afm / name, size_m=(dx * cols, dy * rows))
        assert spec.shape == (rows, cols)
        assert spec.pixel_size_m == pytest.approx((dy, dx))
        assert 0 < spec.z_range_m < 1e-5
