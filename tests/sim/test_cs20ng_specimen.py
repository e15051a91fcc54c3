"""The measured-geometry CS-20NG specimen (afmscan.sim.specimens.cs20ng_specimen, kind 'cs20ng').

The geometry is recovered from the image alone (labelled holes, their coverage-weighted areas
and centroids, the lattice from neighbouring centroids) and compared with what was asked for.
"""

import math

import numpy as np
import pytest
from click.testing import CliRunner
from scipy import ndimage

from afmscan._shared.errors import InputError
from afmscan.cli import main
from afmscan.sim.specimens import cs20ng_specimen, make_specimen

NM = 1e-9


def _holes(spec):
    """Per interior hole (not touching the border): depth, coverage-weighted area and centroid (x, y)."""
    z = spec.z_m
    dy, dx = spec.pixel_size_m
    lab, n = ndimage.label(z < -5 * NM)
    grown = ndimage.grey_dilation(lab, size=3)  # take in the anti-aliased rim pixels
    out = []
    for k, sl in enumerate(ndimage.find_objects(grown), start=1):
        if sl[0].start == 0 or sl[1].start == 0 or sl[0].stop == z.shape[0] or sl[1].stop == z.shape[1]:
            continue
        mask = grown[sl] == k
        depth = -z[sl][mask].min()
        w = np.where(mask, -z[sl] / depth, 0.0)
        yy, xx = np.mgrid[sl]
        out.append((depth, w.sum() * dx * dy, ((xx + 0.5) * w).sum() / w.sum() * dx,
                    ((yy + 0.5) * w).sum() / w.sum() * dy))
    return np.array(out)


def _lattice_from_centroids(cx, cy, pitch_guess):
    """Median nearest-neighbour vectors: a1 within 45 deg of +x, a2 within 45 deg of +y."""
    a1, a2 = [], []
    for x, y in zip(cx, cy):
        v = np.column_stack([cx - x, cy - y])
        r = np.hypot(*v.T)
        for vx, vy in v[(r > 0.7 * pitch_guess) & (r < 1.3 * pitch_guess)]:
            ang = math.degrees(math.atan2(vy, vx))
            if -45 < ang <= 45:
                a1.append((vx, vy))
            elif 45 < ang <= 135:
                a2.append((vx, vy))
    return np.median(a1, axis=0), np.median(a2, axis=0)


def test_geometry_recovered_from_the_image():
    # 512 px on 5 um (9.77 nm pixels), as the instrument's images
    spec = cs20ng_specimen(seed=2, hole_radius_m=126e-9, pitch_m=505e-9, rotation_deg=2.0, shear_rad=0.016)
    h = _holes(spec)
    assert len(h) >= 70
    radius = np.sqrt(h[:, 1] / np.pi)
    # area exact to a small fraction of a pixel: radius within 0.05 nm (a pixel is 9.8 nm)
    assert np.abs(radius - 126e-9).max() < 0.05 * NM
    a1, a2 = _lattice_from_centroids(h[:, 2], h[:, 3], 500e-9)
    assert np.hypot(*a1) == pytest.approx(505e-9, abs=0.05 * NM)
    assert math.degrees(math.atan2(a1[1], a1[0])) == pytest.approx(2.0, abs=0.005)
    between = math.atan2(a2[1], a2[0]) - math.atan2(a1[1], a1[0])
    assert math.pi / 2 - between == pytest.approx(math.atan(0.016), abs=0.1e-3)
    # depths: mean 20 nm, spread 1.5 nm between holes (n ~ 80: sd of the mean 0.17 nm, of the sd ~8 %)
    assert h[:, 0].mean() == pytest.approx(20e-9, abs=0.6 * NM)
    assert h[:, 0].std(ddof=1) == pytest.approx(1.5e-9, rel=0.3)
    # the flat top is exactly 0 away from the holes
    assert spec.z_m.max() == 0.0 and np.mean(spec.z_m == 0.0) > 0.7


def test_hole_count_matches_the_lattice_in_metadata():
    spec = cs20ng_specimen((256, 256), 2.5e-6, seed=5)
    p = spec.metadata["params"]
    (a1x, a1y), (a2x, a2y) = p["lattice_m"]
    ox, oy = p["origin_m"]
    m, n = np.meshgrid(np.arange(-10, 11), np.arange(-10, 11))
    cx, cy = ox + m * a1x + n * a2x, oy + m * a1y + n * a2y
    margin = p["hole_radius_m"] + 2 * spec.pixel_size_m[1]
    inside = (cx > margin) & (cx < 2.5e-6 - margin) & (cy > margin) & (cy < 2.5e-6 - margin)
    assert len(_holes(spec)) == np.count_nonzero(inside)
    assert p["n_holes"] == np.count_nonzero((cx >= 0) & (cx < 2.5e-6) & (cy >= 0) & (cy < 2.5e-6))


def test_walls_steep_by_default_and_ramped_on_request():
    kw = dict(shape=(256, 256), size_m=2.5e-6, seed=1, depth_spread_m=0.0)
    for ramp, check in ((0.0, "steep"), (31e-9, "ramp")):
        spec = cs20ng_specimen(edge_ramp_m=ramp, **kw)
        h = _holes(spec)
        dy, dx = spec.pixel_size_m
        yy, xx = np.mgrid[0:256, 0:256]
        x, y = (xx + 0.5) * dx, (yy + 0.5) * dy
        d = np.min([np.hypot(x - cx, y - cy) for cx, cy in h[:, 2:4]], axis=0)
        frac = -spec.z_m / 20e-9
        sel = (frac > 0.1) & (frac < 0.9) & (d < 200e-9)
        if check == "steep":   # partial pixels only within one pixel of the rim
            assert np.abs(d[sel] - 127.5e-9).max() < dx
        else:                  # the fraction falls linearly over 31 nm around the radius
            slope, icpt = np.polyfit(d[sel], frac[sel], 1)
            assert -1 / slope == pytest.approx(31e-9, rel=0.05)
            assert (0.5 - icpt) / slope == pytest.approx(127.5e-9, abs=0.5 * NM)


def test_seeded_reproducible_and_parameters_recorded():
    a = cs20ng_specimen((96, 96), 1e-6, seed=3, flat_noise_m=0.3e-9)
    b = make_specimen("cs20ng", (96, 96), 1e-6, seed=3, flat_noise_m=0.3e-9)
    c = cs20ng_specimen((96, 96), 1e-6, seed=4, flat_noise_m=0.3e-9)
    np.testing.assert_array_equal(a.z_m, b.z_m)
    assert not np.array_equal(a.z_m, c.z_m)
    p = a.metadata["params"]
    assert a.metadata["kind"] == "cs20ng" and a.metadata["seed"] == 3
    assert p["flat_noise_m"] == 0.3e-9 and p["pitch_m"] == 503.5e-9 and p["rotation_deg"] == 3.0
    flat = a.z_m[cs20ng_specimen((96, 96), 1e-6, seed=3).z_m == 0]
    assert flat.std() == pytest.approx(0.3e-9, rel=0.1)


@pytest.mark.parametrize("kw", [dict(hole_radius_m=300e-9), dict(depth_m=0.0), dict(edge_ramp_m=-1e-9),
                                dict(supersample=0)])
def test_bad_arguments(kw):
    with pytest.raises(InputError):
        cs20ng_specimen((64, 64), 1e-6, **kw)


def test_sample_command_kind_cs20ng(tmp_path):
    out = tmp_path / "cs.npy"
    r = CliRunner().invoke(main, ["sample", "--kind", "cs20ng", "--shape", "64x64", "--size", "1um",
                                  "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    z = np.load(out)
    np.testing.assert_allclose(z, cs20ng_specimen((64, 64), 1e-6, seed=0).z_m)
