"""auto's hold-out on a continuous trace: chunks as long as the gaps are wide, in acquisition order (issue 27)."""

from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from afmscan.plan.paths import plan_path
from afmscan.plan.patterns import mupaths, random_pixels
from afmscan.recon.api import reconstruct
from afmscan.recon.auto import holdout_split, is_trace, trace_chunks
from afmscan.recon.metrics import image_metrics


def _first_visits(plan):
    """The pixels a planned path visits, in the order it first reaches them (positions in pixels)."""
    dy, dx = plan.pixel_size_m
    r, c = plan.positions_m[:, 1] / dy, plan.positions_m[:, 0] / dx
    key = np.rint(r).astype(np.int64) * plan.shape[1] + np.rint(c).astype(np.int64)
    _, first = np.unique(key, return_index=True)
    return r, c, np.sort(first)


@pytest.mark.parametrize("pattern", ["spiral", "rosette", "cycloid", "square-spiral", "lissajous"])
def test_a_path_in_acquisition_order_is_a_trace(pattern):
    plan = plan_path((96, 96), 2e-6, pattern, 0.15, speed_m_per_s=4e-6)
    r, c, first = _first_visits(plan)
    assert is_trace(r[first], c[first])
    held, info = holdout_split(r[first], c[first], 0.15, seed=3)
    assert info["kind"] == "trace" and info["n_groups"] >= 8
    labels, length = trace_chunks(r[first], c[first])
    assert np.all(np.diff(labels) >= 0)                    # chunks are consecutive stretches
    for k in np.unique(labels[held]):                      # held out whole
        assert held[labels == k].all()
    assert held.mean() == pytest.approx(0.15, abs=0.05)
    # the same pixels in row-major order are not a trace (the old hand-over of path scans)
    o = np.lexsort((c[first], np.rint(r[first])))
    assert not is_trace(r[first][o], c[first][o])


def test_chunks_are_as_long_as_the_passes_are_apart():
    for frac in (0.1, 0.2):
        plan = plan_path((128, 128), 5e-6, "spiral", frac, speed_m_per_s=10e-6)
        r, c, first = _first_visits(plan)
        _, length = trace_chunks(r[first], c[first])
        pitch_px = plan.parameters["pitch_m"] / plan.pixel_size_m[0]
        assert length == pytest.approx(pitch_px, rel=0.35)


def test_mupaths_and_points_keep_their_hold_out():
    shape = (64, 64)
    m, seg = mupaths(shape, 0.15, 8, seed=0)
    r = np.concatenate([np.full(L, row, float) for row, _, L in seg])
    c = np.concatenate([np.arange(s, s + L, dtype=float) for _, s, L in seg])
    assert not is_trace(r, c)
    assert holdout_split(r, c, 0.15, seed=1)[1]["kind"] == "paths"
    r, c = np.nonzero(random_pixels(shape, 0.15, seed=0))
    assert not is_trace(r, c)
    assert holdout_split(r, c, 0.15, seed=1)[1]["kind"] == "points"


def test_auto_on_a_drifting_rosette_chooses_the_sparse_fit():
    """The shipped grating along a 10 % rosette, with a z random walk of 0.7 nm/sqrt(s) (the instrument
    profile's) and 0.2 nm noise: held out as single points (the pixels in row-major order, as path scans
    handed them over), auto chose a blend 10 dB below plain DCT; held out as chunks of the trace, a
    sparse fit within 2 dB of it."""
    from afmscan.io import read_specimen

    spec = read_specimen(Path(__file__).parents[2] / "samples" / "cs20ng_grating_5um_256.gwy").levelled()
    z = spec.z_m
    plan = plan_path(z.shape, (spec.x_size_m, spec.y_size_m), "rosette", 0.1, speed_m_per_s=10e-6)
    dy, dx = plan.pixel_size_m
    r, c = plan.positions_m[:, 1] / dy, plan.positions_m[:, 0] / dx
    rng = np.random.default_rng(0)
    h = (ndimage.map_coordinates(z, [r, c], order=1, mode="nearest")
         + np.cumsum(rng.standard_normal(len(r))) * 0.7e-9 * np.sqrt(plan.Ts_s)
         + rng.standard_normal(len(r)) * 0.2e-9)
    _, _, first = _first_visits(plan)
    idx_pix = first[np.argsort(np.rint(r[first]).astype(int) * z.shape[1] + np.rint(c[first]).astype(int))]
    psnr = lambda x: image_metrics(z, x)["psnr_db"]           # noqa: E731
    acq = reconstruct(h[first], r[first], c[first], z.shape, method="auto", return_info=True)
    pix = reconstruct(h[idx_pix], r[idx_pix], c[idx_pix], z.shape, method="auto", return_info=True)
    bp = psnr(reconstruct(h[first], r[first], c[first], z.shape, method="bp"))
    assert acq.holdout["kind"] == "trace" and pix.holdout["kind"] == "points"
    assert acq.method in ("bp", "wbp", "bp-tv")
    assert psnr(acq.image) > psnr(pix.image) + 3.0
    assert psnr(acq.image) > bp - 2.0
