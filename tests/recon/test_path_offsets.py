"""Per-path offsets and slopes estimated jointly with the image (afmscan.recon.path_offsets)."""

import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.recon.api import reconstruct
from afmscan.recon.auto import sample_groups
from afmscan.recon.path_offsets import correct_path_offsets, path_design

SHAPE = (48, 48)
NOISE_M = 0.05e-9


def _surface():
    yy, xx = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    return 2e-9 * np.sin(xx / 9.0 + 0.3) * np.cos(yy / 11.0) + 0.5e-9 * np.sin((xx + yy) / 7.0)


def _paths(seed):
    """Paths of 16 px every second row: two per row, then one in the middle (every path overlaps
    paths two rows away)."""
    rng = np.random.default_rng(seed)
    rows, cols = [], []
    for r in range(0, SHAPE[0], 2):
        starts = (int(rng.integers(0, 8)), int(rng.integers(24, 32))) if r % 4 == 0 else (int(rng.integers(10, 22)),)
        for start in starts:
            rows += [r] * 16
            cols += list(range(start, start + 16))
    return np.asarray(rows, float), np.asarray(cols, float)


def _gauged(rows, cols, d):
    X = np.column_stack([np.ones_like(rows), rows, cols])
    return d - X @ np.linalg.lstsq(X, d, rcond=None)[0]


@pytest.fixture(scope="module", params=("joint", "pairs", "spline"))
def case(request):
    z = _surface()
    rows, cols = _paths(3)
    g = sample_groups(rows, cols)
    s = path_design(rows, cols, g)
    rng = np.random.default_rng(11)
    P = int(g.max()) + 1
    a = rng.normal(0, 1e-9, P)
    b = rng.normal(0, 0.05e-9, P)
    clean = z[rows.astype(int), cols.astype(int)] + rng.normal(0, NOISE_M, rows.size)
    # pairs: compare paths up to twice the path spacing apart (farther pairs add the surface's gradient)
    res = correct_path_offsets(clean + a[g] + b[g] * s, rows, cols, SHAPE, estimator=request.param, n_outer=60,
                               max_gap_px=4)
    return dict(z=z, rows=rows, cols=cols, g=g, s=s, a=a, b=b, clean=clean, res=res)


def test_offsets_and_slopes_recovered(case):
    res, g, s = case["res"], case["g"], case["s"]
    inj = _gauged(case["rows"], case["cols"], case["a"][g] + case["b"][g] * case["s"])
    # the injected errors in the fit's gauge, as per-path offsets
    a_true = np.bincount(g, inj) / np.bincount(g)
    err = res.offsets_m - a_true
    # what a per-path offset can absorb: the noise of a path's mean (16 samples) plus the surface's
    # change between paths 2 rows apart (2 px x its rms gradient across rows)
    gy = np.gradient(case["z"], axis=0)
    tol = NOISE_M / np.sqrt(16) + 2 * np.sqrt(np.mean(gy ** 2))
    assert np.sqrt(np.mean(err ** 2)) < 2 * tol
    assert np.sqrt(np.mean(err ** 2)) < 0.4 * np.std(case["a"])        # most of the offsets removed
    b_true = np.bincount(g, inj * s) / np.bincount(g, s * s)
    assert np.sqrt(np.mean((res.slopes_m_per_px - b_true) ** 2)) < 0.8 * np.std(case["b"])


def test_gauge_no_plane_in_corrections(case):
    res = case["res"]
    corr = np.asarray(case["clean"] + case["a"][case["g"]] + case["b"][case["g"]] * case["s"]) - res.values_m
    X = np.column_stack([np.ones_like(corr), case["rows"], case["cols"]])
    coef = np.linalg.lstsq(X, corr, rcond=None)[0]
    assert np.all(np.abs(coef) * np.array([1, SHAPE[0], SHAPE[1]]) < 1e-3 * np.std(corr))
    # equal-length paths: the offsets have mean zero
    assert abs(res.offsets_m.mean()) < 1e-3 * np.std(res.offsets_m)


def test_correction_improves_image(case):
    z = case["z"]
    err = lambda im: np.sqrt(np.mean((im - im.mean() - z + z.mean()) ** 2))   # noqa: E731
    bad = reconstruct(case["clean"] + case["a"][case["g"]], case["rows"], case["cols"], SHAPE, method="tps")
    assert err(case["res"].image) < 0.7 * err(bad)


@pytest.mark.parametrize("estimator", ["joint", "pairs", "spline"])
def test_no_offsets_nearly_unchanged(estimator):
    z = _surface()
    rows, cols = _paths(4)
    v = z[rows.astype(int), cols.astype(int)]
    res = correct_path_offsets(v, rows, cols, SHAPE, estimator=estimator, max_gap_px=4)
    # the surface's share of a path's fitted offset (as in test_offsets_and_slopes_recovered, without
    # noise): fitted 'offsets' and the image change stay below it
    tol = 2 * np.sqrt(np.mean(np.gradient(z, axis=0) ** 2))
    assert res.diagnostics["offset_rms_m"] < tol
    base = reconstruct(v, rows, cols, SHAPE, method="tps")
    assert np.sqrt(np.mean((res.image - base) ** 2)) < tol


def test_explicit_path_id_and_offsets_only():
    z = _surface()
    rows, cols = _paths(5)
    g = sample_groups(rows, cols)
    a = np.where(g % 2 == 0, 1e-9, -1e-9)
    res = correct_path_offsets(z[rows.astype(int), cols.astype(int)] + a, rows, cols, SHAPE, path_id=g * 10 + 7,
                               slopes=False, method="biharmonic", estimator="spline")
    assert np.all(res.slopes_m_per_px == 0)
    assert res.offsets_m.shape == (g.max() + 1,)
    a_true = np.bincount(g, _gauged(rows, cols, a)) / np.bincount(g)
    assert np.sqrt(np.mean((res.offsets_m - a_true) ** 2)) < 2 * np.sqrt(np.mean(np.gradient(z, axis=0) ** 2))


def test_reconstruct_option():
    z = _surface()
    rows, cols = _paths(6)
    v = z[rows.astype(int), cols.astype(int)]
    res = reconstruct(v, rows, cols, SHAPE, method="tps", return_info=True, path_offsets=True)
    assert res.params["path_offsets"]["n_corrected"] == sample_groups(rows, cols).max() + 1


def test_offset_free_steps_left_alone():
    """Terraces across rows and no offsets: the pairwise prior's fitted variance is zero (the robust
    moment match ignores the pairs across a step), so nothing is corrected; the gate is cross-fitted."""
    rows, cols = _paths(7)
    z = np.where((np.arange(SHAPE[0]) // 6) % 2 == 0, 0.0, 3e-9)[:, None] * np.ones(SHAPE)
    v = z[rows.astype(int), cols.astype(int)]
    res = correct_path_offsets(v, rows, cols, SHAPE, gate=True)
    assert res.diagnostics["offset_prior_sd_m"] == 0.0 and res.diagnostics["offset_rms_m"] == 0.0
    assert res.diagnostics["gate"]["cross_fitted"]
    assert np.array_equal(res.values_m, v)


@pytest.mark.parametrize("kw, msg", [
    (dict(path_id=np.zeros(5, int)), "path_id must have one entry per sample"),
    (dict(path_id="short"), "at least 4 samples"),
    (dict(n_outer=0), "n_outer"),
    (dict(estimator="magic"), "estimator must be one of"),
])
def test_bad_input(kw, msg):
    rows, cols = _paths(1)
    v = np.zeros(rows.size)
    if isinstance(kw.get("path_id"), str):
        pid = np.arange(rows.size) // 16
        pid[:13] = 99             # path 99 gets 13 samples, path 0 only 3
        pid[:3] = 98
        kw = dict(path_id=pid)
    with pytest.raises(InputError, match=msg) as e:
        correct_path_offsets(v, rows, cols, SHAPE, **kw)
    assert "\n" not in str(e.value)


def test_too_few_paths():
    with pytest.raises(InputError, match="at least 2 paths"):
        correct_path_offsets(np.zeros(6), [0, 0, 0, 5, 9, 13], [0, 1, 2, 7, 3, 9], (16, 16))


def test_bench_tiny():
    from afmscan.bench.offsets_bench import format_offsets_table, offsets_case

    yy, xx = np.mgrid[0:64, 0:64]
    z = 3e-9 * np.sin(xx / 8.0) * np.cos(yy / 9.0)
    r = offsets_case(z, fraction=0.2, seed=2, n_outer=20)
    assert r["psnr_corrupted_db"] < r["psnr_clean_db"] - 1
    assert r["psnr_corrected_db"] > r["psnr_corrupted_db"]
    assert r["offset_error_rms_m"] < r["injected_rms_m"]
    table = format_offsets_table({"rows": [{"name": "sine", "seed": 2, **r}],
                                  "summary": {"n_affected": 1, "recovered_median": r["recovered"],
                                              "recovered_mean": r["recovered"],
                                              "no_offset_change_db_mean": r["no_offset_change_db"],
                                              "no_offset_change_db_min": r["no_offset_change_db"]}})
    assert "sine" in table and "target 80 %" in table


def test_cli_bench_and_reconstruct(tmp_path):
    """``afmscan bench offsets`` on one tiny map and ``afmscan reconstruct --path-offsets``."""
    from click.testing import CliRunner

    from afmscan.cli import main
    from afmscan.plan.patterns import mupaths

    yy, xx = np.mgrid[0:64, 0:64]
    z = 3e-9 * np.sin(xx / 8.0) * np.cos(yy / 9.0)
    np.save(tmp_path / "sine_m.npy", z)
    r = CliRunner().invoke(main, ["bench", "offsets", "--images", str(tmp_path / "sine_m.npy"), "--size", "64",
                                  "--seeds", "0", "--fraction", "0.2"])
    assert r.exit_code == 0, r.output
    assert "sine" in r.output and "estimator joint: recovered (cases" in r.output
    m = mupaths(z.shape, 0.2, 6, 0)[0]
    np.savez(tmp_path / "s.npz", mask=m, values=np.where(m, z, 0.0))
    r = CliRunner().invoke(main, ["reconstruct", str(tmp_path / "s.npz"), "--method", "tps", "--path-offsets",
                                  "--out", str(tmp_path / "o.npy"), "--json"])
    assert r.exit_code == 0, r.output
    assert '"path_offsets"' in r.output and (tmp_path / "o.npy").is_file()


def test_joint_solver_matches_dense():
    """The joint estimator's solver (a sparse LU, then conjugate gradients preconditioned by it for another
    ridge) against a dense solve."""
    from scipy import sparse

    from afmscan.recon.path_offsets import _solve_joint

    rng = np.random.default_rng(0)
    N, nt = 30, 6
    G = sparse.random(50, N + nt, density=0.2, random_state=1) + sparse.eye(50, N + nt)
    H0 = (G.T @ G + 1e-3 * sparse.eye(N + nt)).tocsr()
    rhs = rng.normal(size=N + nt)
    perm = rng.permutation(N + nt)
    r1, r2 = np.full(nt, 1e-3), np.full(nt, 3e-2)
    u1, lu, it1 = _solve_joint(H0, rhs, perm, N, r1, tol=1e-12)
    u2, _, it2 = _solve_joint(H0, rhs, perm, N, r2, lu, tol=1e-12)
    for u, r in ((u1, r1), (u2, r2)):
        dense = H0.toarray() + np.diag(np.concatenate([np.zeros(N), r]))
        np.testing.assert_allclose(u, np.linalg.solve(dense, rhs), rtol=1e-8, atol=1e-10 * np.abs(u).max())
    # the single-precision factor's own solve errs by ~1e-7 (its rounding), so a few iterations reach 1e-12
    assert 1 <= it1 < 10 and 1 <= it2 < 50


def test_joint_coarsened_grid(monkeypatch):
    """Above :data:`JOINT_MAX_SIDE` the joint solve runs on a coarser grid and still removes most offsets."""
    from afmscan.recon import path_offsets as po

    monkeypatch.setattr(po, "JOINT_MAX_SIDE", 24)
    z = _surface()
    rows, cols = _paths(3)
    g = sample_groups(rows, cols)
    rng = np.random.default_rng(11)
    a = rng.normal(0, 1e-9, int(g.max()) + 1)
    res = correct_path_offsets(z[rows.astype(int), cols.astype(int)] + a[g], rows, cols, SHAPE, slopes=False,
                               max_gap_px=4)
    assert res.diagnostics["coarsen"] == 2 and res.diagnostics["applied"]
    a_true = np.bincount(g, _gauged(rows, cols, a[g])) / np.bincount(g)
    assert np.sqrt(np.mean((res.offsets_m - a_true) ** 2)) < 0.4 * np.std(a)


def test_joint_links_paths_no_pair_sees():
    """μ-paths whose overlapping neighbours are farther than ``max_gap_px``: the pairwise estimator cannot
    tie their levels together, the joint one does it through the surface."""
    from afmscan.plan.patterns import mupaths

    yy, xx = np.mgrid[0:64, 0:64]
    z = 2e-9 * np.sin(xx / 11.0) * np.cos(yy / 13.0)
    m = mupaths(z.shape, 0.12, 8, 3)[0]
    rows, cols = (x.astype(float) for x in np.nonzero(m))
    g = sample_groups(rows, cols)
    a = np.random.default_rng(4).normal(0, 1e-9, int(g.max()) + 1)
    v = z[m] + a[g]
    a_true = np.bincount(g, _gauged(rows, cols, a[g])) / np.bincount(g)
    err = {}
    for est in ("joint", "pairs"):
        res = correct_path_offsets(v, rows, cols, z.shape, estimator=est, slopes=False, max_gap_px=3, gate=False)
        err[est] = np.sqrt(np.mean((res.offsets_m - a_true) ** 2))
    assert err["joint"] < 0.5 * err["pairs"]
    assert err["joint"] < 0.3 * np.std(a)


def test_auto_uses_offsets_only_on_evidence():
    """``reconstruct(method="auto", path_offsets=True)``: ``auto`` on the corrected samples when the held-out
    paths support the correction (injected offsets), on the measured ones when they do not (none)."""
    z = _surface()
    rows, cols = _paths(3)
    g = sample_groups(rows, cols)
    a = np.random.default_rng(11).normal(0, 1e-9, int(g.max()) + 1)
    clean = z[rows.astype(int), cols.astype(int)]
    err = lambda im: np.sqrt(np.mean((im - im.mean() - z + z.mean()) ** 2))   # noqa: E731
    res = reconstruct(clean + a[g], rows, cols, SHAPE, method="auto", return_info=True, path_offsets=True,
                      max_gap_px=4)
    po = res.params["path_offsets"]
    assert po["applied"] and po["method"] == "auto" and po["gate"]["ratio"] < po["gate"]["threshold"]
    assert err(res.image) < 0.7 * err(reconstruct(clean + a[g], rows, cols, SHAPE, method="auto"))
    res0 = reconstruct(clean, rows, cols, SHAPE, method="auto", return_info=True, path_offsets=True, max_gap_px=4)
    assert not res0.params["path_offsets"]["applied"] or res0.params["path_offsets"]["offset_rms_m"] == 0.0


def test_surface_stats_cumulative_matches_loop():
    """The pairwise priors' surface statistics from cumulative sums equal the window-by-window form."""
    from afmscan.plan.patterns import mupaths
    from afmscan.recon import path_pairs as pp

    yy, xx = np.mgrid[0:64, 0:64]
    z = 2e-9 * np.sin(xx / 5.0) * np.cos(yy / 7.0) + 1e-10 * np.random.default_rng(0).normal(size=(64, 64))
    m = mupaths(z.shape, 0.15, 9, 1)[0]
    rows, cols = (x.astype(float) for x in np.nonzero(m))
    g = sample_groups(rows, cols)
    ok = np.ones(int(g.max()) + 1, bool)
    _, _, n, _, prof = pp._row_profiles(z[m], rows, cols, g, path_design(rows, cols, g), ok)
    fast, slow = pp._surface_stats(prof, n, 6), pp._surface_stats_loop(prof, n, 6)
    assert fast.keys() == slow.keys() and len(fast) > 10
    for k in slow:
        np.testing.assert_allclose(fast[k], slow[k], rtol=1e-9)
