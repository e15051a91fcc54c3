"""Issue 27 (512² ``auto`` <= 1 s): the kernels that replaced numpy/scipy steps of the thin-plate
solver and its conjugate gradients change nothing. With those steps put back (their numpy twins:
numpy's vector operations, scipy's sparse grid transfers, ``np.bincount``, the band factor's
vectorised loop) and the operator kernels kept, the spline and ``auto``'s choice and image are the
same to the bit."""

import importlib
import types

import numpy as np
import pytest

from afmscan.plan.patterns import mupaths, random_pixels
from afmscan.recon import _tps_kernel, _tps_numpy
from afmscan.recon.auto import auto_reconstruct
from afmscan.recon.offgrid import sample_operator

# the module (the package re-exports a function of the same name)
thin_plate = importlib.import_module("afmscan.recon.thin_plate")

#: The kernels added for speed; the others (the operator and the smoother) are the same in both runs.
SPEED_KERNELS = ("band_factor", "restrict", "prolong_add", "accumulate_stencil", "cg_update",
                 "cg_direction")


def _numpy_steps(monkeypatch):
    """Make the numba backend run the numpy twins of :data:`SPEED_KERNELS`."""
    mixed = types.SimpleNamespace(**{n: getattr(_tps_kernel, n) for n in ("residual", "band_update")},
                                  **{n: getattr(_tps_numpy, n) for n in SPEED_KERNELS})
    real = thin_plate._kernels
    monkeypatch.setattr(thin_plate, "_kernels", lambda backend: mixed if backend == "numba" else real(backend))


def _surface(n=64, seed=3):
    rng = np.random.default_rng(seed)
    r, c = np.mgrid[:n, :n]
    z = np.sin(r / 5.0) * np.cos(c / 7.0) + 0.3 * (np.abs(c - n / 2) < 6) + 0.01 * rng.standard_normal((n, n))
    return 1e-9 * z


def _masks(shape):
    return {"mupath": mupaths(shape, 0.15, 9, seed=1)[0], "random": random_pixels(shape, 0.15, seed=1)}


@pytest.mark.parametrize("pattern", ["mupath", "random"])
def test_spline_is_unchanged_by_the_speed_kernels(monkeypatch, pattern):
    z = _surface()
    mask = _masks(z.shape)[pattern]
    r, c = np.nonzero(mask)
    rng = np.random.default_rng(4)
    rows = r + (0.3 * rng.uniform(-1, 1, r.size) if pattern == "random" else 0.0)   # off-grid too

    def fit():
        op = sample_operator(z[mask], rows.astype(float), c.astype(float), z.shape)
        return thin_plate._fit(op, tol=1e-7, backend="numba")
    fast = fit()
    _numpy_steps(monkeypatch)
    assert np.array_equal(fit(), fast)


@pytest.mark.parametrize("pattern", ["mupath", "random"])
def test_auto_choice_and_image_are_unchanged_by_the_speed_kernels(monkeypatch, pattern):
    z = _surface()
    mask = _masks(z.shape)[pattern]
    r, c = np.nonzero(mask)
    fast = auto_reconstruct(z[mask], r, c, z.shape)
    _numpy_steps(monkeypatch)
    ref = auto_reconstruct(z[mask], r, c, z.shape)
    assert (fast.method, fast.params) == (ref.method, ref.params)
    assert np.array_equal(fast.image, ref.image)
    assert [c["holdout_rms_m"] for c in fast.candidates] == [c["holdout_rms_m"] for c in ref.candidates]
