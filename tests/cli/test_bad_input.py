"""Every bad input gets one line on stderr naming the problem, exit status 2, no traceback,
and nothing written.

``python tests/cli/test_bad_input.py`` prints the table of cases and messages that
``docs/errors.md`` shows.
"""

import pathlib
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main


def _npy(tmp, name, z):
    p = tmp / name
    np.save(p, z)
    return p


def _write(tmp, name, data):
    p = tmp / name
    p.write_bytes(data)
    return p


def _huge_npy(tmp):
    """A .npy whose header claims 100 000 x 100 000 float64 (80 GB) but holds no data."""
    p = tmp / "huge.npy"
    with open(p, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (100_000, 100_000)})
    return p


def _good(tmp):
    yy, xx = np.mgrid[0:32, 0:32]
    return _npy(tmp, "good.npy", -20e-9 * (((xx % 8) < 4) & ((yy % 8) < 4)))


def _bad_model(tmp, kind):
    from afmscan.stage import npxy100a, save_model
    from afmscan.stage.axis import AxisModel
    from afmscan.stage.model import assemble_stage

    p = tmp / f"{kind}.npz"
    if kind == "dims":
        np.savez(p, A=np.eye(5), B=np.ones((5, 2)), C=np.ones((2, 5)), Ts=4e-5,
                 orders=np.array([12, 16]), delay_samples=np.array([10, 10]))
        return p
    m = npxy100a()
    x = m.axis("x")
    A = np.array(x.A)
    A[0, 0] = 1.05
    save_model(assemble_stage((AxisModel("x", A, x.B, x.C, 10, x.Ts_s), m.axis("y")), 0.198), p)
    return p


def _csv(tmp, name, text):
    p = tmp / name
    p.write_text(text)
    return p


# (what, how to build the arguments from a temporary folder, a word the message must contain)
CASES = [
    ("missing file", lambda t: ["image", str(t / "nope.png"), "--out", str(t / "o")], "no such file"),
    ("unsupported extension", lambda t: ["image", str(_write(t, "x.xyz", b"123")), "--out", str(t / "o")],
     "xyz"),
    ("corrupt PNG", lambda t: ["image", str(_write(t, "bad.png", b"\x89PNG\r\n\x1a\nxxxx")), "--out", str(t / "o")],
     "PNG"),
    ("corrupt TIFF", lambda t: ["image", str(_write(t, "bad.tif", b"II*\x00garbage")), "--out", str(t / "o")],
     "TIFF"),
    ("truncated GWY", lambda t: ["image", str(_write(t, "bad.gwy", b"GWYPxxxx")), "--out", str(t / "o")], "gwy"),
    ("corrupt GSF", lambda t: ["image", str(_write(t, "bad.gsf", b"Gwyddion Simple Field 1.0\nXRes = 4\n")),
                              "--out", str(t / "o")], "gsf"),
    ("corrupt MI", lambda t: ["image", str(_write(t, "bad.mi", b"fileType Spectroscopy\n")), "--out", str(t / "o")],
     "mi"),
    ("corrupt NID", lambda t: ["image", str(_write(t, "bad.nid", b"[DataSet]\nVersion=2\n")), "--out", str(t / "o")],
     "nid"),
    ("NaN heights", lambda t: ["image", str(_npy(t, "nan.npy", np.full((32, 32), np.nan))), "--out", str(t / "o")],
     "NaN"),
    ("infinite heights", lambda t: ["image", str(_npy(t, "inf.npy", np.where(np.eye(32) > 0, np.inf, 0.0))),
                                   "--out", str(t / "o")], "infinite"),
    ("constant image", lambda t: ["image", str(_npy(t, "flat.npy", np.zeros((32, 32)))), "--out", str(t / "o")],
     "constant"),
    ("1 x N image", lambda t: ["image", str(_npy(t, "line.npy", np.random.default_rng(0).random((1, 64)) * 1e-9)),
                              "--out", str(t / "o")], "1 x 64"),
    ("enormous image", lambda t: ["image", str(_huge_npy(t)), "--out", str(t / "o")], "100000"),
    ("fraction 0", lambda t: ["image", str(_good(t)), "--fraction", "0", "--out", str(t / "o")], "fraction"),
    ("fraction > 1", lambda t: ["image", str(_good(t)), "--fraction", "1.5", "--out", str(t / "o")], "fraction"),
    ("negative size", lambda t: ["image", str(_good(t)), "--size", "-5um", "--out", str(t / "o")], "size"),
    ("zero size", lambda t: ["plan", "--size", "0um"], "size"),
    ("unknown unit", lambda t: ["image", str(_good(t)), "--size", "5parsec", "--out", str(t / "o")], "parsec"),
    ("unknown pattern", lambda t: ["image", str(_good(t)), "--pattern", "hilbert", "--out", str(t / "o")], "hilbert"),
    ("unknown method", lambda t: ["image", str(_good(t)), "--recon", "magic", "--out", str(t / "o")], "magic"),
    ("fraction a path cannot reach", lambda t: ["image", str(_good(t)), "--pattern", "spiral", "--fraction", "0.9",
                                                "--out", str(t / "o")], "at most"),
    ("path faster than the stage", lambda t: ["image", str(_good(t)), "--pattern", "lissajous", "--line-rate",
                                              "5000Hz", "--out", str(t / "o")], "faster than the stage"),
    ("frame time of a target pattern", lambda t: ["image", str(_good(t)), "--pattern", "random", "--frame-time",
                                                  "2s", "--out", str(t / "o")], "frame-time"),
    ("compare: unknown pattern", lambda t: ["compare", str(_good(t)), "--patterns", "spiral,hilbert", "--out",
                                            str(t / "o"), "--scheduler", "synchronous"], "hilbert"),
    ("bad shape", lambda t: ["plan", "--shape", "axb"], "shape"),
    ("model of wrong dimensions", lambda t: ["step", "--model", str(_bad_model(t, "dims"))], "expected A"),
    ("unstable model", lambda t: ["step", "--model", str(_bad_model(t, "unstable"))], "unstable"),
    ("tuning without a solution", lambda t: ["tune", "--weighting", "inverse-optimal", "--freq-scale", "1.0",
                                             "--horizons", "12", "--weights", "1000", "--out", str(t / "tune")],
     "inverse optimal"),
    ("step beyond the travel", lambda t: ["step", "--amplitude", "80um"], "travel"),
    ("existing output folder", lambda t: (t / "exists").mkdir() or
     ["image", str(_good(t)), "--out", str(t / "exists")], "--force"),
    ("samples CSV without heights", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col\n1,2\n")),
                                               "--shape", "8x8", "--out", str(t / "r.npy")], "height"),
    ("samples outside the image", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col,height\n1,20,1e-9\n")),
                                             "--shape", "8x8", "--out", str(t / "r.npy")], "outside"),
    ("NaN sample heights", lambda t: ["reconstruct", str(_csv(t, "s.csv", "row,col,height\n1,2,nan\n2,2,1e-9\n")),
                                      "--shape", "8x8", "--out", str(t / "r.npy")], "NaN"),
    ("FRF file without the channel", lambda t: ["identify", str(_write(t, "f.json", b'{"freqs_Hz": [1, 2]}'))],
     "channel"),
]


def _run(tmp_path, build):
    args = build(tmp_path)
    before = {p.name for p in tmp_path.iterdir()}
    r = CliRunner().invoke(main, args + (["--no-progress"] if args[0] == "image" else []))
    return r, before


@pytest.mark.parametrize("what,build,word", CASES, ids=[c[0] for c in CASES])
def test_bad_input_one_line_exit_2(tmp_path, what, build, word):
    r, before = _run(tmp_path, build)
    err = r.stderr.strip().splitlines()
    assert r.exit_code == 2, (what, r.output)
    assert len(err) == 1 and err[0].startswith("afmscan: error: "), (what, r.stderr)
    assert word.lower() in err[0].lower(), (what, err[0])
    assert "Traceback" not in r.output
    after = {p.name for p in tmp_path.iterdir()}
    assert after == before, f"{what}: wrote {after - before}"


def _table():
    import tempfile

    rows = ["| bad input | command | message (stderr, exit status 2) |", "|---|---|---|"]
    for what, build, _ in CASES:
        with tempfile.TemporaryDirectory() as d:
            t = pathlib.Path(d)
            command = build(t)[0]
        with tempfile.TemporaryDirectory() as d:
            r, _ = _run(pathlib.Path(d), build)
            msg = r.stderr.strip().replace(d + "/", "").replace("|", "\\|")
            rows.append(f"| {what} | `afmscan {command}` | {msg} |")
    return "\n".join(rows)


if __name__ == "__main__":   # the table of docs/errors.md
    sys.stdout.write(_table() + "\n")
