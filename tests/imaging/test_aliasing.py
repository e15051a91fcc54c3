"""The aliasing flag of ``afmscan compare``: a path's pitch, a specimen's dominant period, the criterion."""

import numpy as np
import pytest

from afmscan.imaging.aliasing import HARMONIC_POWER, dominant_period, path_aliasing, path_pitch
from afmscan.plan.paths import plan_path


def _holes(n=256, width_m=5e-6, period_m=500e-9, angle_deg=0.0):
    """Square holes half a period wide, 20 nm deep, pixel centres sampled (a 50 % duty grating)."""
    px = width_m / n
    yy, xx = np.mgrid[0:n, 0:n] * px
    a = np.deg2rad(angle_deg)
    u, v = xx * np.cos(a) + yy * np.sin(a), -xx * np.sin(a) + yy * np.cos(a)
    return -20e-9 * (((u % period_m) < period_m / 2) & ((v % period_m) < period_m / 2))


def test_dominant_period_of_a_grating():
    d = dominant_period(_holes(), (5e-6, 5e-6))
    assert d["period_m"] == pytest.approx(500e-9, rel=0.01)
    assert min(abs(d["angle_deg"]), abs(d["angle_deg"] - 90)) < 0.5
    assert d["harmonic_power"][2] < 1e-3                     # 50 % duty: no even harmonics
    assert 0.05 < d["harmonic_power"][3] < 0.2               # 1/9 for a square wave
    # a rotated lattice: the period holds (the wave vector turns with it)
    r = dominant_period(_holes(angle_deg=20.0), (5e-6, 5e-6))
    assert r["period_m"] == pytest.approx(500e-9, rel=0.03)
    # a longer field in y: the frequency grid differs per axis, the period does not
    z = _holes()[:128]
    assert dominant_period(z, (5e-6, 2.5e-6))["period_m"] == pytest.approx(500e-9, rel=0.01)


def test_dominant_period_of_a_flat_field_is_nan():
    d = dominant_period(np.zeros((16, 16)), (1e-6, 1e-6))
    assert np.isnan(d["period_m"])
    assert path_aliasing(100e-9, d)["aliased"] is False


@pytest.mark.parametrize("pattern,name", [("spiral", "pitch_m"), ("square-spiral", "pitch_m"),
                                          ("rotated-lines", "spacing_m")])
@pytest.mark.parametrize("fraction", [0.1, 0.2])
def test_path_pitch_is_the_planned_spacing(pattern, name, fraction):
    plan = plan_path((128, 128), 5e-6, pattern, fraction, speed_m_per_s=10e-6)
    got = path_pitch(plan.positions_m, plan.shape, plan.size_m)
    # the planned spacing, to the pixel grid's resolution of the measured distances
    assert got == pytest.approx(plan.parameters[name], rel=0.06, abs=plan.pixel_size_m[0] / 2)


def test_zigzag_pitch_is_its_sparse_part():
    """A zigzag's passes rise ``delta`` each, so they lie ``delta`` apart mid-field and ``2 delta`` at
    its edges: the pitch (the spacing of the sparse part) is between the two."""
    plan = plan_path((128, 128), 5e-6, "zigzag", 0.1, speed_m_per_s=10e-6)
    delta = plan.parameters["spacing_m"]
    assert 1.2 * delta < path_pitch(plan.positions_m, plan.shape, plan.size_m) < 2 * delta


def test_criterion():
    period = {"period_m": 500e-9, "field_m": 5e-6, "harmonic_power": {2: 0.0, 3: 0.11, 4: 0.0, 5: 0.04, 7: 0.02}}
    assert path_aliasing(251e-9, period)["reason"] == "nyquist"
    assert not path_aliasing(249e-9, period)["aliased"]     # below half the period, no harmonic locked
    # passes at a fifth of the period: the 5th harmonic beats with them over more than the field
    locked = path_aliasing(500e-9 / 4.96, period)
    assert locked["aliased"] and locked["reason"] == "harmonic 5" and locked["beat_m"] > 5e-6
    # the same harmonic a cycle per field and more away from the passes' frequency: not flagged
    assert not path_aliasing(1 / (5 / 500e-9 + 1.2 / 5e-6), period)["aliased"]
    # a harmonic too weak to count is ignored
    weak = dict(period, harmonic_power={5: HARMONIC_POWER / 2})
    assert not path_aliasing(500e-9 / 4.96, weak)["aliased"]
    # a larger field resolves the beat: the flag needs the beat longer than the field
    assert not path_aliasing(500e-9 / 4.96, dict(period, field_m=20e-6))["aliased"]


def test_shipped_grating_square_spiral_locks_its_fifth_harmonic():
    """The shipped grating at 256²: the 20 % square spiral (pitch 101 nm, 500 / 101 = 4.96) is flagged,
    the 20 % spiral (97 nm, 5.2 passes per period) is not (the finding of issue 27)."""
    from pathlib import Path

    from afmscan.io import read_specimen

    spec = read_specimen(Path(__file__).parents[2] / "samples" / "cs20ng_grating_5um_256.gwy")
    d = dominant_period(spec.levelled().z_m, (spec.x_size_m, spec.y_size_m))
    assert d["period_m"] == pytest.approx(500e-9, rel=0.01)
    flags = {}
    for p in ("square-spiral", "spiral"):
        plan = plan_path(spec.shape, (spec.x_size_m, spec.y_size_m), p, 0.2, speed_m_per_s=10e-6)
        flags[p] = path_aliasing(path_pitch(plan.positions_m, plan.shape, plan.size_m), d)
    assert flags["square-spiral"]["reason"] == "harmonic 5"
    assert not flags["spiral"]["aliased"]


def test_bad_input():
    from afmscan._shared.errors import InputError

    with pytest.raises(InputError, match="2-D"):
        dominant_period(np.zeros(5), (1e-6, 1e-6))
    with pytest.raises(InputError, match="two"):
        path_pitch(np.zeros((1, 2)), (8, 8), (1e-6, 1e-6))
    with pytest.raises(InputError, match="quantile"):
        path_pitch(np.zeros((4, 2)), (8, 8), (1e-6, 1e-6), quantile=0)
