"""Continuous paths and every pattern's plan: in bounds, at the fraction, seeded, at the speed."""

import numpy as np
import pytest

from afmscan._shared.errors import InputError, ResourceLimitError
from afmscan.plan.paths import CONTINUOUS_PATTERNS, FRACTION_RTOL, plan_path, visited_mask
from afmscan.plan.planner import PATTERNS, TARGET_PATTERNS, is_continuous, plan_pattern, plan_scan

SHAPE = (64, 64)
SIZE = 2e-6
SPEED = 2 * SIZE * 1.0          # a 1 Hz raster's tip speed


@pytest.mark.parametrize("pattern", CONTINUOUS_PATTERNS)
@pytest.mark.parametrize("fraction", [0.1, 0.3])
def test_path_in_bounds_at_fraction_and_speed(pattern, fraction):
    p = plan_path(SHAPE, SIZE, pattern, fraction, speed_m_per_s=SPEED)
    dy, dx = p.pixel_size_m
    W, H = (SHAPE[1] - 1) * dx, (SHAPE[0] - 1) * dy
    pos = p.positions_m
    assert pos[:, 0].min() >= -1e-15 and pos[:, 0].max() <= W + 1e-15
    assert pos[:, 1].min() >= -1e-15 and pos[:, 1].max() <= H + 1e-15
    # the fraction: distinct pixels of the reference sampled at Ts, within 1 % (relative)
    assert abs(p.fraction / fraction - 1) <= FRACTION_RTOL
    np.testing.assert_array_equal(p.mask, visited_mask(pos, SHAPE, p.size_m))
    # one setpoint per 40 us sample, at the requested mean speed (the spiral: its CLV speed)
    step = np.hypot(*np.diff(pos, axis=0).T)
    assert step.max() <= SPEED * p.Ts_s * 1.6 + 1e-15
    mean = p.length_m / p.duration_s
    if pattern == "spiral":
        assert 0.9 * SPEED <= mean <= SPEED * 1.001
        assert p.peak_speed_m_per_s == pytest.approx(SPEED, rel=0.01)
    else:
        assert mean == pytest.approx(SPEED, rel=0.01)
    assert p.summary()["fraction"] == p.fraction


@pytest.mark.parametrize("pattern", CONTINUOUS_PATTERNS)
def test_path_is_deterministic_and_speed_only_scales_time(pattern):
    a = plan_path(SHAPE, SIZE, pattern, 0.2, speed_m_per_s=SPEED, seed=3)
    b = plan_path(SHAPE, SIZE, pattern, 0.2, speed_m_per_s=SPEED, seed=3)
    np.testing.assert_array_equal(a.positions_m, b.positions_m)
    c = plan_path(SHAPE, SIZE, pattern, 0.2, speed_m_per_s=4 * SPEED)
    assert c.duration_s == pytest.approx(a.duration_s / 4, rel=0.02)
    assert abs(c.fraction / 0.2 - 1) <= FRACTION_RTOL


@pytest.mark.parametrize("pattern", CONTINUOUS_PATTERNS)
def test_frame_time_sets_the_duration(pattern):
    p = plan_path(SHAPE, SIZE, pattern, 0.15, frame_time_s=0.5)
    assert p.duration_s == pytest.approx(0.5, abs=2 * p.Ts_s)
    assert abs(p.fraction / 0.15 - 1) <= FRACTION_RTOL


@pytest.mark.parametrize("pattern", CONTINUOUS_PATTERNS)
def test_every_fraction_in_range_is_met(pattern):
    """The solver meets a ladder of fractions (the visited count is close to continuous in the density)."""
    for f in (0.16, 0.23, 0.34):
        p = plan_path((40, 40), SIZE, pattern, f, speed_m_per_s=SPEED)
        assert abs(p.fraction / f - 1) <= FRACTION_RTOL, (pattern, f, p.fraction)


def test_fraction_out_of_reach_names_the_limit():
    with pytest.raises(InputError, match=r"at most 0\.7\d+ of the pixels \(the spiral covers the disc"):
        plan_path(SHAPE, SIZE, "spiral", 0.9, speed_m_per_s=SPEED)
    with pytest.raises(InputError, match=r"rosette.*at most"):
        plan_path(SHAPE, SIZE, "rosette", 0.95, speed_m_per_s=SPEED)
    with pytest.raises(InputError, match=r"sparsest path visits 0\.\d+"):
        plan_path(SHAPE, SIZE, "lissajous", 0.01, speed_m_per_s=SPEED)
    # too fast for the sample clock: the message says how far apart the samples are
    with pytest.raises(InputError, match=r"samples are .* px apart"):
        plan_path(SHAPE, SIZE, "zigzag", 0.5, speed_m_per_s=2e-6 / 64 / 40e-6 * 4)


def test_bad_path_input():
    with pytest.raises(InputError, match="unknown path pattern"):
        plan_path(SHAPE, SIZE, "hilbert", 0.1, speed_m_per_s=SPEED)
    with pytest.raises(InputError, match="not both"):
        plan_path(SHAPE, SIZE, "spiral", 0.1, speed_m_per_s=SPEED, frame_time_s=1.0)
    with pytest.raises(InputError, match="not both"):
        plan_path(SHAPE, SIZE, "spiral", 0.1)
    with pytest.raises(InputError, match="fraction"):
        plan_path(SHAPE, SIZE, "spiral", 1.5, speed_m_per_s=SPEED)
    with pytest.raises(InputError, match="angle"):
        plan_path(SHAPE, SIZE, "rotated-lines", 0.1, speed_m_per_s=SPEED, angle_rad=2.0)
    with pytest.raises(ResourceLimitError, match="samples"):
        plan_path(SHAPE, SIZE, "square-spiral", 0.5, speed_m_per_s=1e-9)


def test_path_parameters_change_the_path():
    a = plan_path(SHAPE, SIZE, "rotated-lines", 0.2, speed_m_per_s=SPEED, angle_rad=0.2)
    b = plan_path(SHAPE, SIZE, "rotated-lines", 0.2, speed_m_per_s=SPEED)
    assert a.parameters["angle_rad"] == 0.2 and b.parameters["angle_rad"] == pytest.approx(np.deg2rad(30))
    assert not np.array_equal(a.mask, b.mask)
    c = plan_path(SHAPE, SIZE, "cycloid", 0.2, speed_m_per_s=SPEED, bands=2)
    assert c.parameters["bands"] == 2 and abs(c.fraction / 0.2 - 1) <= FRACTION_RTOL


@pytest.mark.parametrize("pattern", ["random", "mupath", "lines"])
@pytest.mark.parametrize("fraction", [0.1, 0.3])
def test_target_plans_in_bounds_at_fraction_and_seeded(pattern, fraction):
    a = plan_pattern(SHAPE, SIZE, pattern, fraction, seed=5)
    s = a.segments
    assert s[:, 0].min() >= 0 and s[:, 0].max() < SHAPE[0]
    assert s[:, 1].min() >= 0 and (s[:, 1] + s[:, 2]).max() <= SHAPE[1]
    # whole lines on 64 rows come in steps of 1/64: the fraction is met to a percentage point
    assert abs(a.fraction - fraction) <= 0.01
    b = plan_pattern(SHAPE, SIZE, pattern, fraction, seed=5)
    np.testing.assert_array_equal(a.segments, b.segments)
    c = plan_pattern(SHAPE, SIZE, pattern, fraction, seed=6)
    assert not np.array_equal(a.mask, c.mask)


def test_plan_pattern_dispatch():
    assert PATTERNS == TARGET_PATTERNS + CONTINUOUS_PATTERNS and len(PATTERNS) == 12
    assert all(is_continuous(p) for p in CONTINUOUS_PATTERNS)
    assert not any(is_continuous(p) for p in TARGET_PATTERNS)
    with pytest.raises(InputError, match="unknown pattern"):
        is_continuous("hilbert")
    p = plan_pattern(SHAPE, SIZE, "spiral", 0.1, speed_m_per_s=SPEED)
    assert p.continuous and p.n_targets == 0 and p.segments.shape == (0, 3)
    with pytest.raises(InputError, match="continuous path"):
        plan_scan(SHAPE, SIZE, "spiral", 0.1)
    with pytest.raises(InputError, match="frame-time"):
        plan_pattern(SHAPE, SIZE, "mupath", 0.1, frame_time_s=1.0)


def test_path_plan_csv(tmp_path):
    from afmscan.plan.planner import save_plan_csv

    p = plan_path((16, 16), SIZE, "spiral", 0.3, speed_m_per_s=20 * SPEED)
    save_plan_csv(p, tmp_path / "p.csv")
    data = np.loadtxt(tmp_path / "p.csv", delimiter=",", skiprows=1)
    assert data.shape == (p.n_samples, 4)
    np.testing.assert_allclose(data[:, 2:], p.positions_m)


def test_path_positions_rebuild_a_plan():
    from afmscan.plan.paths import path_positions

    p = plan_path(SHAPE, SIZE, "spiral", 0.2, speed_m_per_s=SPEED)
    pos, v = path_positions("spiral", SHAPE, (SIZE, SIZE), 1.0 / p.parameters["pitch_m"], speed_m_per_s=SPEED)
    np.testing.assert_allclose(pos, p.positions_m, rtol=0, atol=1e-15)
    q = plan_path(SHAPE, SIZE, "lissajous", 0.2, speed_m_per_s=SPEED)
    pos, _ = path_positions("lissajous", SHAPE, (SIZE, SIZE), q.parameters["n"], speed_m_per_s=SPEED)
    np.testing.assert_allclose(pos, q.positions_m, rtol=0, atol=1e-15)
