"""Non-square pixels drawn with their true aspect in every output, and the multi-channel ``.gwy``.

The specimen is 32 lines x 64 points over 1 x 1 µm (pixels twice as tall as wide, like the
Nanosurf file of 256 x 512 px over 3.97 x 3.97 µm): every output must show it square.
"""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main

ROWS, COLS, SIZE_M = 32, 64, 1e-6


@pytest.fixture(scope="module")
def aniso_run(tmp_path_factory):
    from afmscan.io.writers import write_gwy

    tmp = tmp_path_factory.mktemp("aniso")
    yy, xx = np.mgrid[0:ROWS, 0:COLS]
    z = -20e-9 * (((xx % 16) < 8) & ((yy % 8) < 4))          # square holes in µm, 8 x 4 px
    spec = tmp / "aniso.gwy"
    write_gwy(spec, z, SIZE_M, SIZE_M)
    out = tmp / "run"
    r = CliRunner().invoke(main, ["image", str(spec), "--fraction", "0.3", "--out", str(out), "--no-progress",
                                  "--json"])
    assert r.exit_code == 0, r.output
    return out, json.loads(r.output)


def test_the_run_knows_its_non_square_pixels(aniso_run):
    _, rep = aniso_run
    assert rep["specimen"]["shape"] == [ROWS, COLS]
    assert rep["specimen"]["size_m"] == pytest.approx([SIZE_M, SIZE_M])
    dy, dx = rep["specimen"]["pixel_size_m"]
    assert dy == pytest.approx(2 * dx)


def test_gwy_channels_have_the_physical_size_and_read_back(aniso_run):
    import gwyfile
    from gwyfile.util import get_datafields

    from afmscan.imaging.outputs import GWY_CHANNELS
    from afmscan.recon.uncertainty import sampled_mask

    out, rep = aniso_run
    fields = get_datafields(gwyfile.load(str(out / "reconstruction.gwy")))
    assert list(fields) == [GWY_CHANNELS[k] for k in ("reconstruction", "raster", "specimen", "mask")]
    for name, f in fields.items():
        assert f.data.shape == (ROWS, COLS), name
        assert f.xreal == pytest.approx(SIZE_M) and f.yreal == pytest.approx(SIZE_M), name
    np.testing.assert_array_equal(fields[GWY_CHANNELS["reconstruction"]].data, np.load(out / "reconstruction.npy"))
    s = np.genfromtxt(out / "samples.csv", delimiter=",", names=True)
    mask = fields[GWY_CHANNELS["mask"]].data
    np.testing.assert_array_equal(mask, sampled_mask(s["row"], s["col"], (ROWS, COLS)).astype(float))
    assert 0.2 < mask.mean() < 0.6                                # about the sampled fraction (0.3)
    assert str(fields[GWY_CHANNELS["mask"]].si_unit_z.unitstr) == ""
    spec = fields[GWY_CHANNELS["specimen"]].data                  # the levelled specimen: holes 20 nm deep
    assert np.ptp(spec) == pytest.approx(rep["specimen"]["z_range_m"], rel=1e-9)
    raster = fields[GWY_CHANNELS["raster"]].data
    assert not np.array_equal(raster, spec) and np.ptp(raster) > 0.5 * np.ptp(spec)


def test_gwy_reads_back_in_gwyddion(aniso_run):
    gwyddionpy = pytest.importorskip("gwyddionpy", reason="gwyddionpy (Gwyddion's own reader) is not installed")
    from afmscan.imaging.outputs import GWY_CHANNELS

    out, _ = aniso_run
    try:
        g = gwyddionpy.load(str(out / "reconstruction.gwy"))
    except Exception as exc:                        # the converter binary is a separate package
        pytest.skip(f"gwyddionpy cannot load files here: {exc}")
    names = list(g.channels)
    for key in ("reconstruction", "raster", "specimen", "mask"):
        assert GWY_CHANNELS[key] in names, names
    ch = g.channels[GWY_CHANNELS["reconstruction"]]
    assert ch.xreal == pytest.approx(SIZE_M) and ch.yreal == pytest.approx(SIZE_M)
    assert ch.data.shape == (ROWS, COLS)
    np.testing.assert_allclose(ch.data, np.load(out / "reconstruction.npy"), rtol=1e-12, atol=0)  # row 0 the top


def _box_of_outline(img):
    """Width and height of the black frame around the image in a reconstruction.png."""
    black = np.all(img[..., :3] < 30, axis=-1)
    col = np.argmax(black.sum(axis=0))                      # the frame's left side: the longest black column
    rows = np.flatnonzero(black[:, col])
    top = rows[0]
    cols = np.flatnonzero(black[top, col:]) + col
    right = cols[np.flatnonzero(np.diff(cols) > 1)[0]] if np.any(np.diff(cols) > 1) else cols[-1]  # not the bar's
    return right - col, rows[-1] - rows[0]


def test_png_outputs_have_the_true_aspect(aniso_run):
    from PIL import Image

    from afmscan.io.read_gwy import read_gwy
    from afmscan.viz.run_figure import run_comparison_figure

    out, _ = aniso_run
    w, h = _box_of_outline(np.asarray(Image.open(out / "reconstruction.png").convert("RGB")))
    assert w == pytest.approx(h, rel=0.02), (w, h)                # square, not 2:1
    z = np.load(out / "reconstruction.npy")
    spec = read_gwy(out / "reconstruction.gwy", channel="Height (specimen, levelled)").z_m
    fig = run_comparison_figure(spec, z, (SIZE_M, SIZE_M), spec)
    try:
        fig.canvas.draw()
        images = [ax for ax in fig.axes if ax.images]
        assert len(images) == 4
        for ax in images:
            b = ax.get_window_extent()
            assert b.width / b.height == pytest.approx(1.0, rel=0.02), (ax.get_title(), b)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
    with Image.open(out / "comparison.png") as im:
        assert im.size[0] > 2 * im.size[1]                          # the panels side by side, each square


def test_rerun_draws_the_pixels_with_their_aspect(aniso_run):
    from rerun.chunk import RrdReader

    from afmscan.viz.rerun_blueprint import ENTITY
    from afmscan.viz.rerun_recording import ASPECT_ENTITIES

    out, _ = aniso_run
    reader = RrdReader(str(out / "run.rrd"))
    scales = {}
    for key in ASPECT_ENTITIES:
        for c in reader.stream().filter(content=ENTITY[key], is_static=True).to_chunks():
            rb = c.to_record_batch()
            if "Transform3D:scale" in rb.schema.names:
                scales[key] = rb.column("Transform3D:scale").to_pylist()[0][0]
    drawn = {"specimen", "reconstruction", "raster", "error", "plan", "tip", "trail", "samples"}
    assert drawn <= set(scales), scales
    for key, sc in scales.items():
        assert sc == pytest.approx([1.0, 2.0, 1.0]), key            # x as is, each line twice as tall
    bounds = []                                                      # the replay's field, scaled the same
    for c in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = c.to_record_batch()
        if "VisualBounds2D:range" in rb.schema.names:
            bounds += [r[0] for r in rb.column("VisualBounds2D:range").to_pylist()]
    assert bounds == [{"x_range": [0.0, COLS * 1.0], "y_range": [0.0, ROWS * 2.0]}]
    views = []                                       # the image views look from the parent, so the scale applies
    for c in reader.stream(store=reader.blueprints()[0]).to_chunks():
        rb = c.to_record_batch()
        if "ViewBlueprint:space_origin" in rb.schema.names:
            views += [o[0] for o in rb.column("ViewBlueprint:space_origin").to_pylist()]
    assert views.count("/images") >= 4 and ENTITY["specimen"] not in views, views
