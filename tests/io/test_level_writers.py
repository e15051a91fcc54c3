import numpy as np
import pytest

from afmscan.io import align_rows_median, level, level_plane, write_gsf, write_gwy, write_npy, write_png
from afmscan.io.writers import write_image


def _tilted(h=40, w=50, seed=0):
    rng = np.random.default_rng(seed)
    rr, cc = np.mgrid[0:h, 0:w]
    feature = 2e-9 * (np.hypot(rr - h / 2, cc - w / 2) < 8)
    offsets = rng.normal(0, 1e-9, (h, 1))
    return 1e-6 + 3e-10 * cc - 2e-10 * rr + feature + offsets, feature


def test_level_plane_removes_plane_exactly():
    rr, cc = np.mgrid[0:30, 0:20]
    z = 5e-7 + 1e-9 * cc + 3e-9 * rr
    assert np.abs(level_plane(z)).max() < 1e-20
    zn = z.copy()
    zn[3, 4] = np.nan
    out = level_plane(zn)
    assert np.isnan(out[3, 4]) and np.nanmax(np.abs(out)) < 1e-20


def test_align_rows_median_and_level():
    z, feature = _tilted()
    a = align_rows_median(z)
    assert np.allclose(np.median(a, axis=1), 0, atol=1e-18)
    lv = level(z)
    assert np.allclose(np.median(lv, axis=1), 0, atol=1e-18)
    # the tilt and line offsets are gone: what is left is the feature (up to row offsets)
    res = lv - feature
    res -= np.median(res, axis=1, keepdims=True)
    assert np.abs(res).max() < 0.2e-9
    with pytest.raises(ValueError):
        level(np.zeros(5))


def test_writers_round_trip(tmp_path):
    import gwyfile

    z, _ = _tilted()
    z = level(z)
    p = write_npy(tmp_path / "a.npy", z)
    assert np.array_equal(np.load(p), z)
    with pytest.raises(FileExistsError):
        write_npy(tmp_path / "a.npy", z)
    write_npy(tmp_path / "a.npy", 2 * z, overwrite=True)
    assert np.array_equal(np.load(tmp_path / "a.npy"), 2 * z)

    g = write_gwy(tmp_path / "a.gwy", z, 5e-6, 4e-6, "Height")
    fields = gwyfile.util.get_datafields(gwyfile.load(str(g)))
    f = fields["Height"]
    assert np.allclose(f.data, z) and f.xreal == 5e-6 and f.yreal == 4e-6

    s = write_gsf(tmp_path / "a.gsf", z, 5e-6, 4e-6, "t")
    raw = s.read_bytes()
    end = raw.index(b"\0")
    head = raw[:end].decode()
    assert head.startswith("Gwyddion Simple Field 1.0\n")
    keys = dict(line.split(" = ") for line in head.strip().splitlines()[1:])
    assert keys["XRes"] == "50" and keys["YRes"] == "40" and float(keys["XReal"]) == 5e-6
    assert keys["XYUnits"] == "m" and keys["ZUnits"] == "m"
    start = (end // 4 + 1) * 4
    assert set(raw[end:start]) == {0} and start % 4 == 0
    data = np.frombuffer(raw[start:], "<f4").reshape(40, 50)
    assert np.allclose(data, z, rtol=1e-6, atol=1e-15)

    for px in (None, 1e-8, (2e-8, 1e-8)):
        out = write_png(tmp_path / f"a{px is None}{np.ndim(px)}.png", z, px, "title")
        assert out.read_bytes()[:4] == b"\x89PNG"
    assert not [q for q in tmp_path.iterdir() if q.name.endswith(".tmp")]   # temp files gone


def test_writer_argument_checks(tmp_path):
    z = np.zeros((4, 4))
    with pytest.raises(ValueError):
        write_gwy(tmp_path / "b.gwy", z, -1, 1e-6, "x")
    with pytest.raises(ValueError):
        write_npy(tmp_path / "b.npy", np.zeros(3))
    with pytest.raises(FileNotFoundError):
        write_npy(tmp_path / "nodir" / "b.npy", z)
    with pytest.raises(ValueError):
        write_image(tmp_path / "b.txt", z)
    with pytest.raises(ValueError):
        write_image(tmp_path / "b.gwy", z)          # needs the pixel size
    write_image(tmp_path / "b.gsf", z, pixel_size_m=1e-9)
    assert (tmp_path / "b.gsf").exists()


def test_level_real_image(shared_data):
    z = np.load(shared_data / "afm" / "grid_topo_fwd_m.npy")
    lv = level(z)
    assert lv.shape == z.shape and np.all(np.isfinite(lv))
    assert np.allclose(np.median(lv, axis=1), 0, atol=1e-15)
    assert np.ptp(lv) < np.ptp(z)      # the tilt is gone


def test_png_is_drawn_without_matplotlib(tmp_path):
    import subprocess
    import sys

    code = ("import sys, numpy as np; from afmscan.io.writers import write_png; "
            f"write_png({str(tmp_path / 'p.png')!r}, np.outer(np.arange(40), np.ones(30)) * 1e-9, 1e-8, 't'); "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
    from PIL import Image

    im = Image.open(tmp_path / "p.png")
    assert im.mode == "RGB" and im.size[0] > 330 and im.size[1] > 440      # 40 x 30 px drawn 440 px high
    px = np.asarray(im)
    assert len(np.unique(px.reshape(-1, 3), axis=0)) > 30       # a colour ramp, a bar, labels
