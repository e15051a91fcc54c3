"""Property tests (hypothesis) of the planner: in bounds, no overlap, at the fraction, seeded."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from afmscan.plan.planner import plan_scan

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(st.integers(8, 80), st.integers(8, 80), st.sampled_from(["random", "mupath", "lines"]),
       st.floats(0.05, 0.5), st.integers(0, 10_000))
def test_plans_in_bounds_unique_and_at_the_fraction(h, w, pattern, fraction, seed):
    L = max(1, w // 10)
    size = (w * 10e-9, h * 10e-9)
    try:
        p = plan_scan((h, w), size, pattern, fraction, seed, mupath_length_m=L * 10e-9)
    except ValueError as exc:            # a fraction that non-overlapping μ-paths cannot reach
        assert "out of reach" in str(exc)
        return
    s = p.segments
    assert np.all((s[:, 0] >= 0) & (s[:, 0] < h) & (s[:, 1] >= 0) & (s[:, 1] + s[:, 2] <= w))
    cover = np.zeros((h, w), int)
    for r, c, n in s:
        cover[r, c:c + n] += 1
    assert cover.max() == 1
    tol = {"random": 1.0 / (h * w), "mupath": L / (h * w), "lines": 1.0 / h}[pattern]
    assert abs(p.fraction - fraction) <= tol + 1e-12
    again = plan_scan((h, w), size, pattern, fraction, seed, mupath_length_m=L * 10e-9)
    np.testing.assert_array_equal(again.segments, s)
