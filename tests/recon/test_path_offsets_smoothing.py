"""The joint offset estimator's image weight chosen by held-out paths (``joint_smoothing="cv"``)."""

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan._shared.errors import InputError
from afmscan.cli import main
from afmscan.recon import path_offsets as po
from afmscan.plan.patterns import mupaths
from afmscan.recon.api import reconstruct
from afmscan.recon.auto import sample_groups
from afmscan.recon.metrics import image_metrics
from afmscan.recon.path_offsets import (JOINT_SMOOTHING, JOINT_SMOOTHING_BOUNDS, JOINT_SMOOTHING_STEP,
                                        correct_path_offsets, path_design)

N = 64
NOISE_M = 0.1e-9          # the near-flat surface's white roughness, per pixel
PATH_PX = 8


def _flat_case(seed):
    """A near-flat, roughness-dominated surface (like a polished substrate) on 15 % μ-paths of 8 px, with
    1 nm rms offsets and 0.05 nm/px slopes per path: the thin-plate image at the fixed weight interpolates
    the roughness and lets it into the offsets."""
    yy, xx = np.mgrid[0:N, 0:N]
    rng = np.random.default_rng(seed)
    z = 0.3e-9 * np.sin(xx / 17.0) * np.cos(yy / 19.0) + NOISE_M * rng.normal(size=(N, N))
    m = mupaths(z.shape, 0.15, PATH_PX, seed)[0]
    rows, cols = (x.astype(float) for x in np.nonzero(m))
    g = sample_groups(rows, cols)
    s = path_design(rows, cols, g)
    P = int(g.max()) + 1
    inj = rng.normal(0, 1e-9, P)[g] + rng.normal(0, 0.05e-9, P)[g] * s
    X = np.column_stack([np.ones_like(rows), rows, cols])
    inj_g = inj - X @ np.linalg.lstsq(X, inj, rcond=None)[0]        # in the fit's (plane-free) gauge
    return z, rows, cols, z[m], z[m] + inj, inj_g


@pytest.fixture(scope="module", params=(0, 2))
def flat(request):
    z, rows, cols, v, vo, inj_g = _flat_case(request.param)
    seed = request.param
    out = {}
    for js in ("cv", JOINT_SMOOTHING):
        out[js] = correct_path_offsets(vo, rows, cols, z.shape, joint_smoothing=js, seed=seed)
    return dict(z=z, rows=rows, cols=cols, v=v, vo=vo, inj_g=inj_g, res=out)


def test_selected_weight_recovers_near_the_true_offsets_ceiling(flat):
    z, rows, cols, v, vo = (flat[k] for k in ("z", "rows", "cols", "v", "vo"))

    def psnr(vals):
        return image_metrics(z, reconstruct(vals, rows, cols, z.shape, method="tps"))["psnr_db"]

    clean, bad = psnr(v), psnr(vo)
    ceiling = (psnr(vo - flat["inj_g"]) - bad) / (clean - bad)     # the true corrections put back
    rec = {js: (psnr(r.values_m) - bad) / (clean - bad) for js, r in flat["res"].items()}
    # the selection recovers within a tenth of what the true corrections would (the fixed weight: 0.70-0.83)
    assert rec["cv"] >= 0.9 * ceiling
    assert rec["cv"] > rec[JOINT_SMOOTHING]
    # corrections' error at the samples: a path's mean over its 8 samples has the roughness's error
    # NOISE_M / sqrt(8), its neighbours' as much again; 3 sd of that
    err = np.sqrt(np.mean((vo - flat["res"]["cv"].values_m - flat["inj_g"]) ** 2))
    assert err < 3 * NOISE_M * np.sqrt(2.0 / PATH_PX)


def test_selection_walk_and_its_record(flat):
    d = flat["res"]["cv"].diagnostics
    assert d["joint_smoothing_selected"] and d["applied"]
    scores = {float(k): x for k, x in d["gate"]["smoothing_scores"].items()}
    best = d["joint_smoothing"]
    assert best == min(scores, key=scores.get) and d["gate"]["with"] == scores[best]
    assert best > JOINT_SMOOTHING                     # the roughness needs a stiffer image than the default
    lo, hi = JOINT_SMOOTHING_BOUNDS
    # the walk stopped because the next weight was worse or out of bounds
    up = float(f"{best * JOINT_SMOOTHING_STEP:.12g}")
    assert up > hi * (1 + 1e-9) or scores[up] >= scores[best]
    assert d["gate"]["without"] > d["gate"]["with"]
    fixed = flat["res"][JOINT_SMOOTHING].diagnostics
    assert not fixed["joint_smoothing_selected"] and "smoothing_scores" not in fixed["gate"]
    assert fixed["joint_smoothing"] == JOINT_SMOOTHING


def test_no_selection_without_offset_evidence():
    """Offset-free data: the pairwise prior is zero, no weight is tried and nothing corrected."""
    z, rows, cols, v, _, _ = _flat_case(3)
    yy, xx = np.mgrid[0:N, 0:N]
    smooth = 2e-9 * np.sin(xx / 9.0) * np.cos(yy / 11.0)
    vs = smooth[rows.astype(int), cols.astype(int)]
    res = correct_path_offsets(vs, rows, cols, z.shape)
    if res.diagnostics["offset_prior_sd_m"] == 0.0:
        assert not res.diagnostics["joint_smoothing_selected"]
        assert np.array_equal(res.values_m, vs)
    else:                                             # a prior from the surface: the gate must still hold
        base = reconstruct(vs, rows, cols, z.shape, method="tps")
        assert np.sqrt(np.mean((res.image - base) ** 2)) < 2 * np.sqrt(np.mean(np.gradient(smooth, axis=0) ** 2))


@pytest.mark.parametrize("bad", [-1.0, 0.0, "gcv", True, float("nan")])
def test_bad_joint_smoothing(bad):
    z, rows, cols, v, _, _ = _flat_case(1)
    with pytest.raises(InputError, match="joint_smoothing") as e:
        correct_path_offsets(v, rows, cols, z.shape, joint_smoothing=bad)
    assert "\n" not in str(e.value)


def test_fixed_weight_on_a_coarsened_grid(monkeypatch):
    """Above ``JOINT_MAX_SIDE`` (a coarsened joint solve) the weight is not selected: there the hold-out
    ranked the weights unlike the offsets' errors."""
    monkeypatch.setattr(po, "JOINT_MAX_SIDE", 32)
    z, rows, cols, _, vo, _ = _flat_case(0)
    d = correct_path_offsets(vo, rows, cols, z.shape).diagnostics
    assert d["coarsen"] == 2 and d["joint_smoothing_coarse"]
    assert not d["joint_smoothing_selected"] and d["joint_smoothing"] == JOINT_SMOOTHING


def test_cli_bad_joint_smoothing():
    """``afmscan bench offsets --joint-smoothing`` takes cv or a number: anything else is exit 2."""
    r = CliRunner().invoke(main, ["bench", "offsets", "--joint-smoothing", "often"])
    assert r.exit_code == 2 and "--joint-smoothing" in r.output
