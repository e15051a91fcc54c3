"""The off-grid (bilinear) sampling operator, the thin-plate solver and the auto selection."""

import json

import numpy as np
import pytest

from afmscan.plan import mupaths, random_pixels
from afmscan.recon import (image_metrics, reconstruct, sample_operator, thin_plate)
from afmscan.recon.auto import auto_reconstruct, holdout_split, sample_groups

RNG = np.random.default_rng(11)


def _dot(a, b):
    return float(np.vdot(np.ravel(a), np.ravel(b)))


def _positions(n, shape, rng):
    r = rng.uniform(-0.5, shape[0] - 0.5 - 1e-9, n)
    c = rng.uniform(-0.5, shape[1] - 0.5 - 1e-9, n)
    return r, c


@pytest.mark.parametrize("operator", ["bilinear", "nearest"])
@pytest.mark.parametrize("shape", [(9, 13), (32, 32)])
def test_adjoint(operator, shape):
    r, c = _positions(60, shape, RNG)
    r[:4] = [-0.5, shape[0] - 0.5 - 1e-9, 0.0, 3.0]      # both borders and pixel centres
    op = sample_operator(RNG.standard_normal(60), r, c, shape, operator)
    x, v = RNG.standard_normal(shape), RNG.standard_normal(op.n)
    assert _dot(op.forward(x), v) == pytest.approx(_dot(x, op.adjoint(v)), rel=1e-12)


def test_bilinear_is_exact_on_planes_and_a_selection_at_centres():
    shape = (12, 17)
    rr, cc = np.mgrid[0:12, 0:17]
    plane = 0.3 * rr - 0.7 * cc + 2.0
    r = RNG.uniform(0, 11, 200)
    c = RNG.uniform(0, 16, 200)
    op = sample_operator(np.zeros(200), r, c, shape)
    assert np.allclose(op.forward(plane), 0.3 * op.rows - 0.7 * op.cols + 2.0, atol=1e-12)
    assert not op.on_grid and np.all(np.isclose(np.asarray(op.matrix.sum(axis=1)).ravel(), 1))
    # integer positions: a selection of distinct pixels, A A^T = I
    on = sample_operator(np.arange(5.0), [0, 1, 2, 11, 5], [0, 3, 16, 16, 9], shape)
    assert on.on_grid and on.index.tolist() == [0, 20, 50, 203, 94]
    assert np.allclose((on.matrix @ on.matrix.T).toarray(), np.eye(5))
    assert np.array_equal(on.forward(plane), plane.ravel()[on.index])


def test_majoriser_and_norm_bound():
    shape = (8, 9)
    r, c = _positions(40, shape, RNG)
    op = sample_operator(RNG.standard_normal(40), r, c, shape)
    ata = (op.matrix.T @ op.matrix).toarray()
    maj = np.diag(op.column_sums().ravel()) - ata
    assert np.linalg.eigvalsh(maj).min() > -1e-12           # diag(A^T 1) >= A^T A
    true = np.linalg.norm(op.matrix.toarray(), 2) ** 2
    assert true <= op.norm2() <= 1.05 * true


@pytest.mark.parametrize("operator", ["bilinear", "nearest"])
def test_duplicates_are_merged_to_their_mean(operator):
    op = sample_operator([1.0, 3.0, 5.0], [2.25, 2.25, 4.0], [1.5, 1.5, 4.0], (8, 8), operator)
    assert op.n == 2 and sorted(op.values.tolist()) == [2.0, 5.0]
    assert sorted(op.counts.tolist()) == [1, 2]


@pytest.mark.parametrize("values,rows,cols,msg", [
    ([np.nan], [0], [0], "NaN"),
    ([np.inf], [0], [0], "NaN or infinite"),
    ([1.0], [np.nan], [0], "finite"),
    ([1.0], [3.5], [0], "outside"),
    ([1.0], [-0.51], [0], "outside"),
    ([1.0], [0], [3.5], "outside"),
    ([1.0, 2.0], [0], [0], "length"),
    ([], [], [], "no samples"),
])
def test_bad_samples_one_line_errors(values, rows, cols, msg):
    with pytest.raises(ValueError, match=msg) as e:
        sample_operator(values, rows, cols, (4, 4))
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="operator"):
        sample_operator([1.0], [0], [0], (4, 4), operator="cubic")


def _surface(n=96, seed=0):
    rng = np.random.default_rng(seed)
    rr, cc = np.mgrid[0:n, 0:n] / n
    z = 4e-9 * np.sin(2 * np.pi * (1.5 * rr + cc)) + 2e-9 * np.cos(2 * np.pi * 3 * cc)
    return z + 1e-12 * rng.standard_normal((n, n))


def _sample_off_grid(z, mask, jitter, seed):
    """Heights at jittered positions around the mask's pixels (bilinear, like the stage)."""
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    r, c = np.nonzero(mask)
    rf = np.clip(r + rng.uniform(-jitter, jitter, r.size), 0, z.shape[0] - 1)
    cf = np.clip(c + rng.uniform(-jitter, jitter, c.size), 0, z.shape[1] - 1)
    return ndimage.map_coordinates(z, [rf, cf], order=3, mode="nearest"), rf, cf


@pytest.mark.parametrize("method", ["tps", "wbp", "auto"])
def test_off_grid_operator_beats_rounding(method):
    z = _surface()
    m = random_pixels(z.shape, 0.15, seed=3)
    v, rf, cf = _sample_off_grid(z, m, 0.45, 4)
    bil = image_metrics(z, reconstruct(v, rf, cf, z.shape, method=method))["psnr_db"]
    near = image_metrics(z, reconstruct(v, rf, cf, z.shape, method=method,
                                        operator="nearest"))["psnr_db"]
    assert bil > near + 3.0, (bil, near)


def test_thin_plate_matches_scikit_image_biharmonic():
    z = _surface(80, seed=1)
    m = random_pixels(z.shape, 0.15, seed=5)
    r, c = np.nonzero(m)
    ours = image_metrics(z, thin_plate(z[m], r, c, z.shape))
    ref = image_metrics(z, reconstruct(z[m], r, c, z.shape, method="biharmonic"))
    assert abs(ours["psnr_db"] - ref["psnr_db"]) < 0.1 and ours["ssim"] > ref["ssim"] - 0.005


def test_thin_plate_backends_agree_and_plane_is_reproduced():
    rr, cc = np.mgrid[0:40, 0:40]
    z = 1e-7 + 2e-10 * rr - 1e-10 * cc
    m = random_pixels(z.shape, 0.1, seed=2)
    r, c = np.nonzero(m)
    for energy in ("thin-plate", "laplacian"):
        a = thin_plate(z[m], r, c, z.shape, backend="numba", dtype=np.float64, n_iter=40,
                       tol=1e-10, energy=energy)
        b = thin_plate(z[m], r, c, z.shape, backend="numpy", dtype=np.float64, n_iter=40,
                       tol=1e-10, energy=energy)
        assert np.abs(a - b).max() < 1e-6 * np.ptp(z)
    a = thin_plate(z[m], r, c, z.shape, energy="thin-plate", dtype=np.float64, n_iter=40, tol=1e-10)
    assert np.abs(a - z).max() < 1e-3 * np.ptp(z)           # planes cost no bending: exact
    with pytest.raises(ValueError, match="energy"):
        thin_plate(z[m], r, c, z.shape, energy="elastic")
    with pytest.raises(ValueError, match="smoothing"):
        thin_plate(z[m], r, c, z.shape, smoothing=0)
    with pytest.raises(ValueError, match="backend"):
        thin_plate(z[m], r, c, z.shape, backend="fortran")


def test_groups_and_holdout_kinds():
    assert sample_groups([0, 0, 0, 1, 1, 5], [1, 2, 3, 3, 4, 0]).tolist() == [0, 0, 0, 1, 1, 2]
    shape = (64, 64)
    m, _ = mupaths(shape, 0.15, 8, seed=0)
    r, c = np.nonzero(m)
    held, info = holdout_split(r, c, 0.15, seed=1)
    assert info["kind"] == "paths"
    g = sample_groups(r, c)
    for k in np.unique(g[held]):                           # whole paths are held out
        assert held[g == k].all()
    m = random_pixels(shape, 0.15, seed=0)
    r, c = np.nonzero(m)
    held, info = holdout_split(r, c, 0.15, seed=1)
    assert info["kind"] == "points" and info["n_held"] == round(0.15 * r.size)
    with pytest.raises(ValueError, match="fraction"):
        holdout_split(r, c, 0.9)


def test_auto_is_deterministic_under_a_seed_and_reports_its_choice():
    z = _surface(64, seed=2)
    m, _ = mupaths(z.shape, 0.2, 8, seed=1)
    r, c = np.nonzero(m)
    a = auto_reconstruct(z[m], r, c, z.shape, seed=3)
    b = auto_reconstruct(z[m], r, c, z.shape, seed=3)
    assert np.array_equal(a.image, b.image) and a.method == b.method and a.params == b.params
    assert a.holdout_rms_m == b.holdout_rms_m and a.holdout["kind"] == "paths"
    assert a.method in ("tps", "wbp", "bp-tv", "blend") and len(a.candidates) >= 5
    best = min(x["holdout_rms_m"] for x in a.candidates)
    assert a.holdout_rms_m >= best and np.isfinite(a.holdout_rel)
    from afmscan.recon.auto import EVIDENCE_Z, SMOOTH_PREFERENCE, candidate_bias

    chosen = [x for x in a.candidates if x["chosen"]]
    assert len(chosen) == 1 and chosen[0]["name"] == a.method
    # the fixed smooth preference on raw scores (the default before issue 27)
    p = auto_reconstruct(z[m], r, c, z.shape, seed=3, selection="preference")
    smooth_raw = min(x["holdout_rms_m"] for x in p.candidates if x["name"] == "tps")
    assert p.method == "tps" or p.holdout_rms_m <= SMOOTH_PREFERENCE["paths"] * smooth_raw
    # selection by calibrated evidence (the default): exactly one chosen; the best corrected
    # score with the evidence wins; the smooth ones are never corrected (tests/recon/test_auto_selection.py)
    e = a
    chosen = [x for x in e.candidates if x["chosen"]]
    assert len(chosen) == 1 and chosen[0]["name"] == e.method
    for x in e.candidates:
        assert x["corrected_rms_m"] == pytest.approx(x["holdout_rms_m"] * x["bias"], rel=1e-12)
        if x["name"] == "tps":
            assert x["bias"] == 1.0 and x["evidence_z"] is None
        else:
            assert x["bias"] == candidate_bias("paths", x["name"], x["params"])
    top = min((x for x in e.candidates if x["evidence"]), key=lambda x: x["corrected_rms_m"], default=None)
    if chosen[0]["name"] == "tps":          # no candidate has the evidence
        assert top is None
    else:
        assert chosen[0] is top and top["evidence_z"] > EVIDENCE_Z
    with pytest.raises(ValueError, match="selection"):
        auto_reconstruct(z[m], r, c, z.shape, selection="magic")
    js = json.loads(json.dumps(a.summary()))
    assert js["method"] == a.method and js["holdout"]["seed"] == 3
    other = auto_reconstruct(z[m], r, c, z.shape, seed=4)
    assert other.holdout["n_held"] > 0
    assert np.array_equal(reconstruct(z[m], r, c, z.shape, seed=3), a.image)   # the default
    with pytest.raises(ValueError, match="candidate"):
        auto_reconstruct(z[m], r, c, z.shape, candidates=("magic",))
    with pytest.raises(ValueError, match="8 samples"):
        auto_reconstruct(z[m][:5], r[:5], c[:5], z.shape)


def test_return_info_for_fixed_methods():
    z = _surface(32)
    m = random_pixels(z.shape, 0.3, seed=0)
    r, c = np.nonzero(m)
    res = reconstruct(z[m], r, c, z.shape, method="wbp", return_info=True)
    assert res.method == "wbp" and np.isnan(res.holdout_rms_m) and res.candidates == []
    assert np.array_equal(res.image, reconstruct(z[m], r, c, z.shape, method="wbp"))


def test_auto_on_real_maps_not_worse_than_biharmonic(shared_data):
    """Reported-set maps (not tuned on), 128² crops: auto within the issue's margins."""
    from afmscan.io import level

    for name in ("circles_topo_fwd_m.npy", "squares_holes_topo_fwd_m.npy"):
        z = level(np.load(shared_data / "afm" / name).astype(float))[64:192, 64:192]
        m = random_pixels(z.shape, 0.15, seed=0)
        r, c = np.nonzero(m)
        a = image_metrics(z, reconstruct(z[m], r, c, z.shape))
        b = image_metrics(z, reconstruct(z[m], r, c, z.shape, method="biharmonic"))
        assert a["psnr_db"] >= b["psnr_db"] - 0.1 and a["ssim"] >= b["ssim"] - 0.005, (name, a, b)
