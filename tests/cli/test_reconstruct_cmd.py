import json

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main
from afmscan.plan import random_pixels


def _image(n=32):
    rr, cc = np.mgrid[0:n, 0:n] / n
    return 1e-7 + 4e-9 * np.sin(2 * np.pi * (rr + cc)) + 1e-9 * np.cos(6 * rr)


def _csv(path, z, mask, extra=True, jitter=0.0):
    r, c = np.nonzero(mask)
    rng = np.random.default_rng(0)
    rf = np.clip(r + rng.uniform(-jitter, jitter, r.size), 0, z.shape[0] - 1)
    with open(path, "w") as f:
        f.write("t_s,height,row,col,x_m\n" if extra else "row,col,height\n")
        for i, (a, b) in enumerate(zip(rf, c)):
            v, a, b = float(z[r[i], b]), float(a), int(b)
            f.write(f"{i * 1e-3},{v!r},{a!r},{b},{b * 1e-8}\n" if extra else f"{a!r},{b},{v!r}\n")
    return path


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_reconstruct_csv_round_trip(tmp_path):
    z = _image()
    m = random_pixels(z.shape, 0.4, seed=0)
    src = _csv(tmp_path / "s.csv", z, m, extra=True, jitter=0.3)
    out = tmp_path / "r.npy"
    res = _run("reconstruct", src, "--shape", "32x32", "--out", out)
    assert res.exit_code == 0, res.output
    assert "32x32" in res.output and out.exists()
    est = np.load(out)
    assert est.shape == z.shape and np.allclose(est[m], z[m], atol=0.05 * np.ptp(z))
    assert np.linalg.norm(est - z) / np.linalg.norm(z - z.mean()) < 0.1
    # no overwrite without --force
    res = _run("reconstruct", src, "--shape", "32x32", "--out", out)
    assert res.exit_code == 2 and "--force" in res.output
    res = _run("reconstruct", src, "--shape", "32", "--out", out, "--force", "--method", "linear", "--json")
    assert res.exit_code == 0, res.output
    facts = json.loads(res.output)
    assert facts["method"] == "linear" and facts["shape"] == [32, 32]


def test_reconstruct_npz_and_formats(tmp_path):
    z = _image()
    m = random_pixels(z.shape, 0.3, seed=1)
    np.savez(tmp_path / "a.npz", mask=m, values=np.where(m, z, 0.0))
    np.savez(tmp_path / "b.npz", mask=m, values=z[m])
    ra = _run("reconstruct", tmp_path / "a.npz", "--out", tmp_path / "a.npy")
    rb = _run("reconstruct", tmp_path / "b.npz", "--out", tmp_path / "b.npy", "--method", "bp-vtv")
    assert ra.exit_code == 0 and rb.exit_code == 0, ra.output + rb.output
    assert np.load(tmp_path / "a.npy").shape == (32, 32)
    for ext in ("png", "gwy", "gsf"):
        r = _run("reconstruct", tmp_path / "b.npz", "--out", tmp_path / f"c.{ext}", "--pixel-size", "10nm")
        assert r.exit_code == 0, r.output
        assert (tmp_path / f"c.{ext}").stat().st_size > 1000
    import gwyfile

    fields = gwyfile.util.get_datafields(gwyfile.load(str(tmp_path / "c.gwy")))
    f = next(iter(fields.values()))
    assert f.xreal == pytest.approx(32 * 10e-9)
    # the second channel is the sample mask: 1 exactly where a sample was measured
    mask = [v for k, v in fields.items() if k.startswith("Sample mask")]
    assert len(mask) == 1 and np.array_equal(mask[0].data.astype(bool), m)
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize("setup,args,msg", [
    (None, ["missing.csv", "--shape", "8x8"], "no such"),
    ("nocol", ["s.csv", "--shape", "8x8"], "missing column"),
    ("nan", ["s.csv", "--shape", "8x8"], "NaN"),
    ("ok", ["s.csv", "--shape", "4x4"], "outside"),
    ("ok", ["s.csv", "--shape", "8x8", "--method", "magic"], "unknown method"),
    ("ok", ["s.csv", "--shape", "8by8"], "--shape"),
    ("ok", ["s.csv"], "--shape"),
    ("ok", ["s.csv", "--shape", "8x8", "--out", "x.bmp"], ".npy"),
    ("ok", ["s.csv", "--shape", "8x8", "--out", "x.tif"], "--pixel-size"),
    ("ok", ["s.csv", "--shape", "8x8", "--out", "x.gwy"], "--pixel-size"),
    ("bad", ["s.csv", "--shape", "8x8"], "line 3"),
    ("npz", ["m.npz", "--shape", "9x9"], "differs"),
])
def test_reconstruct_errors(tmp_path, monkeypatch, setup, args, msg):
    monkeypatch.chdir(tmp_path)
    rows = {"ok": "row,col,height\n1,2,1e-9\n6,7,2e-9\n5,5,3e-9\n",
            "nocol": "row,column,height\n1,2,1e-9\n",
            "nan": "row,col,height\n1,2,nan\n3,3,1e-9\n",
            "bad": "row,col,height\n1,2,1e-9\n1,x,2e-9\n"}
    if setup in rows:
        (tmp_path / "s.csv").write_text(rows[setup])
    if setup == "npz":
        np.savez(tmp_path / "m.npz", mask=np.eye(8, dtype=bool), values=np.arange(8.0))
    if "--out" not in args:
        args = args + ["--out", "o.npy"]
    res = _run("reconstruct", *args)
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("afmscan: error:") and msg in lines[0], res.output
    assert not (tmp_path / "o.npy").exists()


def test_list_methods():
    res = _run("reconstruct", "x.csv", "--list-methods")
    assert res.exit_code == 0 and "biharmonic" in res.output and "wbp" in res.output


def test_reconstruct_auto_reports_its_choice(tmp_path):
    z = _image()
    m = random_pixels(z.shape, 0.3, seed=1)
    src = _csv(tmp_path / "s.csv", z, m, extra=False, jitter=0.2)
    res = _run("reconstruct", src, "--shape", "32x32", "--out", tmp_path / "a.npy", "--json")
    assert res.exit_code == 0, res.output
    facts = json.loads(res.stdout)
    assert facts["method"] == "auto"
    ch = facts["choice"]
    assert ch["method"] in ("tps", "wbp", "bp", "bp-tv", "blend", "hybrid")
    assert ch["holdout"]["kind"] == "points" and ch["holdout_rms_m"] > 0
    res = _run("reconstruct", src, "--shape", "32x32", "--out", tmp_path / "b.npy", "--lam", "0.01")
    assert res.exit_code == 2 and "--lam does not apply to auto" in res.output


def test_a_run_folders_samples_need_no_shape_or_pixel_size(tmp_path):
    """``reconstruct RUN/samples.csv``: the run folder's report.json knows the grid and the pixel size."""
    from afmscan.io import read_specimen

    yy, xx = np.mgrid[0:40, 0:48]
    np.save(tmp_path / "g.npy", -20e-9 * (((xx % 8) < 4) & ((yy % 8) < 4)))
    r = CliRunner().invoke(main, ["image", str(tmp_path / "g.npy"), "--size", "2.4um", "--out", str(tmp_path / "run"),
                                  "--no-progress", "--no-raster", "--no-rrd"])
    assert r.exit_code == 0, r.output
    r = _run("reconstruct", tmp_path / "run" / "samples.csv", "--method", "tps", "--out", str(tmp_path / "r.gwy"), "--json")
    assert r.exit_code == 0, r.output
    assert tuple(json.loads(r.output)["shape"]) == (40, 48)
    back = read_specimen(tmp_path / "r.gwy")
    assert back.z_m.shape == (40, 48) and back.x_size_m == pytest.approx(2.4e-6, rel=1e-9)
    # a CSV that is not in a run folder still needs --shape
    (tmp_path / "lone.csv").write_bytes((tmp_path / "run" / "samples.csv").read_bytes())
    r = _run("reconstruct", tmp_path / "lone.csv", "--method", "tps", "--out", str(tmp_path / "l.npy"))
    assert r.exit_code == 2 and "--shape" in r.output
