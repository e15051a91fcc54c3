"""Property test (hypothesis): a fully sampled image comes back unchanged from every method."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st


@settings(max_examples=15, deadline=None)
@given(st.integers(8, 40), st.integers(8, 40), st.integers(0, 1000),
       st.sampled_from(["wbp", "bp", "tv", "biharmonic", "linear"]))
def test_fully_sampled_image_comes_back(h, w, seed, method):
    from afmscan.recon.api import reconstruct

    z = np.random.default_rng(seed).standard_normal((h, w)) * 1e-9
    r, c = np.mgrid[0:h, 0:w]
    out = reconstruct(z.ravel(), r.ravel(), c.ravel(), (h, w), method=method)
    np.testing.assert_allclose(out, z, rtol=0, atol=1e-6 * np.ptp(z))
