"""Per-path offsets on a surface with edges: terraces whose steps cross the μ-paths obliquely.

A step running along a row between two paths looks exactly like an offset between them; one crossing the
paths does not (a path's own samples see it). The estimate must tell the two apart on a terraced surface.
"""

import numpy as np
import pytest

from afmscan.plan.patterns import mupaths
from afmscan.recon.api import reconstruct
from afmscan.recon.auto import sample_groups
from afmscan.recon.metrics import image_metrics
from afmscan.recon import path_offsets as po
from afmscan.recon.path_offsets import correct_path_offsets, path_design

N = 64
STEP_M = 1e-9             # terrace height
TERRACE_PX = 16.0         # terrace width, across the steps
NOISE_M = 0.05e-9
PATH_PX = 8
OFFSET_M = 2e-9           # injected, rms (the case)
SLOPE_M_PER_PX = 0.1e-9


def _terraces(seed):
    """Terraces with steps at 29° to the columns (so every step crosses the row-wise paths), a gentle
    smooth component and white noise; 15 % μ-paths of 8 px with offsets and slopes per path."""
    yy, xx = np.mgrid[0:N, 0:N]
    rng = np.random.default_rng(seed)
    u = xx * np.cos(0.5) + yy * np.sin(0.5)
    z = (STEP_M * np.floor(u / TERRACE_PX) + 0.3e-9 * np.sin(xx / 13.0) * np.cos(yy / 17.0)
         + NOISE_M * rng.normal(size=(N, N)))
    m = mupaths(z.shape, 0.15, PATH_PX, seed)[0]
    rows, cols = (x.astype(float) for x in np.nonzero(m))
    g = sample_groups(rows, cols)
    s = path_design(rows, cols, g)
    P = int(g.max()) + 1
    inj = rng.normal(0, OFFSET_M, P)[g] + rng.normal(0, SLOPE_M_PER_PX, P)[g] * s
    X = np.column_stack([np.ones_like(rows), rows, cols])
    inj_g = inj - X @ np.linalg.lstsq(X, inj, rcond=None)[0]        # the fit's (plane-free) gauge
    return z, rows, cols, z[m], z[m] + inj, inj_g


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_terraces_offsets_within_a_step(seed):
    z, rows, cols, v, vo, inj_g = _terraces(seed)
    res = correct_path_offsets(vo, rows, cols, z.shape, seed=seed)
    assert res.diagnostics["applied"]
    err = np.sqrt(np.mean((vo - res.values_m - inj_g) ** 2))
    # a path's level is fixed against its neighbours' several rows away: where a step runs between them
    # it can be taken for an offset of one step. Were every other path misplaced by a step, the rms error
    # would be STEP / sqrt(2); the noise's share (a path mean: NOISE / sqrt(8)) is negligible beside it
    assert err < STEP_M / np.sqrt(2)

    # and the image is better for it
    base = image_metrics(z, reconstruct(vo, rows, cols, z.shape, method="tps"))["psnr_db"]
    assert image_metrics(z, res.image)["psnr_db"] > base


@pytest.mark.parametrize("mode", ("all", "along"))
def test_reweighting_with_unit_weights_is_the_plain_estimate(mode):
    """The edge-aware reweighting (research; off by default) with a threshold no curvature reaches gives every
    term weight 1, so it re-solves the plain system: the same offsets to the solver's tolerance. With a low
    threshold it moves them."""
    z, rows, cols, _, vo, _ = _terraces(0)
    g = sample_groups(rows, cols)
    s = path_design(rows, cols, g)
    ok = np.ones(int(g.max()) + 1, bool)
    plain = po._joint(vo, rows, cols, z.shape, g, s, ok, True, po.MAX_GAP_PX)
    same = po._joint(vo, rows, cols, z.shape, g, s, ok, True, po.MAX_GAP_PX, n_irls=1, edge_k=1e12,
                     edge_floor=0.1, edge_mode=mode)
    moved = po._joint(vo, rows, cols, z.shape, g, s, ok, True, po.MAX_GAP_PX, n_irls=1, edge_k=0.3,
                      edge_floor=0.1, edge_mode=mode)
    assert same[2]["n_irls"] == 1
    scale = np.sqrt(np.mean(plain[0] ** 2))
    np.testing.assert_allclose(same[0], plain[0], atol=1e-4 * scale)
    assert np.sqrt(np.mean((moved[0] - plain[0]) ** 2)) > 1e-3 * scale
