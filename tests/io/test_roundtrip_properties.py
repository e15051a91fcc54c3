"""Property test (hypothesis): NPY/GWY/GSF round trips keep heights and physical size."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st


@settings(max_examples=20, deadline=None)
@given(st.integers(2, 40), st.integers(2, 40), st.floats(1e-8, 1e-4), st.floats(1e-8, 1e-4),
       st.integers(0, 1000), st.sampled_from([".npy", ".gwy", ".gsf"]))
def test_file_round_trips_keep_data_and_size(tmp_path_factory, h, w, xs, ys, seed, ext):
    from afmscan.io.read import read_specimen
    from afmscan.io.writers import write_gsf, write_gwy, write_npy

    z = np.random.default_rng(seed).standard_normal((h, w)) * 1e-9
    path = tmp_path_factory.mktemp("rt") / f"z{ext}"
    if ext == ".npy":
        write_npy(path, z)
        spec = read_specimen(path, size_m=(xs, ys))
    elif ext == ".gwy":
        write_gwy(path, z, xs, ys)
        spec = read_specimen(path)
    else:
        write_gsf(path, z, xs, ys)
        spec = read_specimen(path)
    rtol = 1e-6 if ext == ".gsf" else 0         # gsf stores float32
    np.testing.assert_allclose(spec.z_m, z, rtol=rtol, atol=1e-7 * np.abs(z).max() if rtol else 0)
    assert spec.x_size_m == pytest.approx(xs, rel=1e-6) and spec.y_size_m == pytest.approx(ys, rel=1e-6)
