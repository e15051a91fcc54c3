import numpy as np
import pytest

from afmscan.viz.adaptive_figure import plot_rounds


def test_plot_rounds_writes_a_figure_once(tmp_path):
    rng = np.random.default_rng(0)
    z = rng.standard_normal((40, 40)) * 1e-9
    segs = np.array([[3, 0, 8], [10, 5, 8], [20, 20, 8], [30, 10, 8], [35, 25, 8]])
    rk = np.array([0, 0, 1, 2, 2])
    recs = [{"a_priori": True, "data_rounds": 0, "n_targets": 2, "n_samples_used": 0},
            {"a_priori": False, "data_rounds": 1, "n_targets": 1, "n_samples_used": 16},
            {"a_priori": False, "data_rounds": 2, "n_targets": 2, "n_samples_used": 24}]
    est = [None, z * 0.5, z * 0.8]
    path = tmp_path / "rounds.png"
    out = plot_rounds(str(path), z, segs, rk, recs, est, z, z * 0.9, segs[:3], {"adaptive": (30.0, 0.9, 10.0),
                                                                             "fixed": (28.0, 0.8, 10.0)}, title="t")
    assert out == str(path) and path.stat().st_size > 10_000
    with pytest.raises(FileExistsError):
        plot_rounds(str(path), z, segs, rk, recs, est, z)


def test_plot_rounds_palette_is_smaller_and_indexed(tmp_path):
    from PIL import Image

    rng = np.random.default_rng(1)
    z = rng.standard_normal((64, 64)) * 1e-9
    segs = np.array([[3, 0, 8], [10, 5, 8], [20, 20, 8]])
    rk = np.array([0, 1, 1])
    recs = [{"a_priori": True, "data_rounds": 0, "n_targets": 1, "n_samples_used": 0},
            {"a_priori": False, "data_rounds": 1, "n_targets": 2, "n_samples_used": 8}]
    full = plot_rounds(str(tmp_path / "full.png"), z, segs, rk, recs, [None, z], z)
    small = plot_rounds(str(tmp_path / "small.png"), z, segs, rk, recs, [None, z], z, colours=64)
    im = Image.open(small)
    assert im.mode == "P" and len(im.getcolors()) <= 64
    assert im.size == Image.open(full).size
    assert (tmp_path / "small.png").stat().st_size < (tmp_path / "full.png").stat().st_size
    from afmscan.viz.rerun_blueprint import ROUND_COLOURS

    used = {c for _, c in im.convert("RGB").getcolors()}
    assert tuple(ROUND_COLOURS[1][:3]) in used          # the round lines keep their colour
