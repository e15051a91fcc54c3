"""Levelling before scoring (afmscan.recon.reference_level): raster lines and μ-path samples."""

import doctest

import numpy as np
import pytest

import afmscan.recon.reference_level as rl
from afmscan._shared.errors import InputError
from afmscan.recon.reference_level import detrend_lines, level_reference_raster, reference_mupaths
from afmscan.sim.specimens import cs20ng_specimen


def test_doctests():
    assert doctest.testmod(rl).failed == 0


def test_level_removes_injected_per_line_offsets_and_slopes():
    spec = cs20ng_specimen((128, 128), 1.25e-6, seed=1, rotation_deg=1.5)
    z = spec.z_m
    rng = np.random.default_rng(0)
    off = rng.normal(0, 5e-9, (128, 1))
    slope = rng.normal(0, 0.2e-9, (128, 1))              # up to ~50 nm across a line
    raw = z + off + slope * np.arange(128)[None, :]
    lev, (c1, c2) = level_reference_raster(raw)
    assert c1 < 64 <= c2
    # the chosen columns are on the flat top in every line, so the specimen comes back exactly
    assert np.all(z[:, [c1, c2]] == 0)
    np.testing.assert_allclose(lev, z, rtol=0, atol=1e-20)
    np.testing.assert_array_equal(lev[:, [c1, c2]], 0)
    # given columns are used as given
    lev2, cols = level_reference_raster(raw, (c1, c2))
    assert cols == (c1, c2) and np.array_equal(lev, lev2)


def test_detrend_lines_zero_mean_and_slope():
    rng = np.random.default_rng(2)
    d = detrend_lines(rng.normal(size=(5, 30)) + np.arange(30) * 3.0)
    x = np.arange(30) - 14.5
    np.testing.assert_allclose(d.mean(axis=1), 0, atol=1e-12)
    np.testing.assert_allclose(d @ x, 0, atol=1e-9)


def test_mupaths_remove_injected_path_offsets_and_creep():
    rng = np.random.default_rng(3)
    n_paths, per = 40, 50
    path = np.repeat(np.arange(n_paths), per)
    t = np.arange(n_paths * per) * 0.01 + 0.3
    surface = np.where(rng.random(path.size) < 0.3, -20e-9, 0.0)
    surface[::per] = 0.0                                   # every path sees the flat top
    offsets = rng.normal(0, 3e-9, n_paths)[path]
    creep = 4e-9 * np.log(t + 0.5)
    out = reference_mupaths(surface + offsets + creep, t, path, t0_s=0.5)
    # the creep is removed up to a constant per path, which the max referencing takes out;
    # what is left is the creep fit's bias from the holes and the unknown per-path offsets
    err = np.abs(out - surface).max()
    without = np.abs(reference_mupaths(surface + offsets + creep, t, path, creep_detrend=False) - surface).max()
    assert without > 1.5e-9                              # the creep within a path stays ...
    assert err < 0.4e-9 and err < without / 5            # ... unless detrended
    np.testing.assert_allclose(reference_mupaths(surface + offsets, t, path, creep_detrend=False),
                               surface, atol=1e-22)
    # each path's maximum is 0
    assert np.allclose([out[path == k].max() for k in range(n_paths)], 0)
    # t0 found by the search (biased by the holes, like the fit itself) still halves the error
    auto = reference_mupaths(surface + offsets + creep, t, path)
    assert np.abs(auto - surface).max() < without / 2


@pytest.mark.parametrize("args", [
    (np.zeros(3), np.zeros(4), np.zeros(3, int)),
    (np.zeros(3), np.zeros(3), np.zeros(3)),
    (np.array([np.nan, 0, 0]), np.zeros(3), np.zeros(3, int)),
])
def test_mupaths_bad_input(args):
    with pytest.raises(InputError):
        reference_mupaths(*args)


def test_level_bad_input():
    with pytest.raises(InputError, match="flat_columns"):
        level_reference_raster(np.zeros((4, 8)), (3, 3))
    with pytest.raises(InputError, match="2-D"):
        level_reference_raster(np.zeros(8))
