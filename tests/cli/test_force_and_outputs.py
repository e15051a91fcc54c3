"""--force replaces only afmscan's own earlier output; stopping a multi-file command says what was kept;
file system errors and library wording become the CLI's own sentences.

Every test that could write into the current folder first moves into its own temporary folder:
a regression must never replace the folder the tests run in.
"""

import errno
import os
import signal

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan._shared.errors import InputError
from afmscan.cli import main
from afmscan.cli._app import _one_line

_FAST_IMAGE = ["--no-progress", "--no-raster", "--no-rrd"]


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def _good(folder, name="good.npy"):
    yy, xx = np.mgrid[0:32, 0:32]
    folder.mkdir(parents=True, exist_ok=True)
    np.save(folder / name, -20e-9 * (((xx % 8) < 4) & ((yy % 8) < 4)))
    return folder / name


def _tree(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _writers(good, out):
    return {"image": ["image", str(good), "--out", str(out)] + _FAST_IMAGE,
            "compare": ["compare", str(good), "--out", str(out), "--patterns", "random", "--fractions", "0.1",
                        "--line-rates", "1Hz", "--scheduler", "synchronous", "--no-cache", "--quiet"],
            "export": ["export", "--out", str(out)]}


@pytest.mark.parametrize("command", ["image", "compare", "export"])
def test_force_never_deletes_a_users_folder(tmp_path, command):
    good = _good(tmp_path / "in")
    user = tmp_path / "work"
    user.mkdir()
    (user / "thesis.tex").write_text("two years of work")
    (user / "data").mkdir()
    (user / "data" / "scan.gwy").write_bytes(b"GWYP precious")
    before = _tree(user)
    r = CliRunner().invoke(main, _writers(good, user)[command] + ["--force"])
    assert r.exit_code == 2 and "not written by afmscan" in r.stderr, r.output
    assert len(r.stderr.strip().splitlines()) == 1
    assert _tree(user) == before


@pytest.mark.parametrize("command", ["image", "export"])
def test_force_over_own_output_works_and_stops_at_a_foreign_file(tmp_path, command):
    good = _good(tmp_path / "in")
    out = tmp_path / "o"
    argv = _writers(good, out)[command]
    assert CliRunner().invoke(main, argv).exit_code == 0
    r = CliRunner().invoke(main, argv)
    assert r.exit_code == 2 and "--force" in r.stderr, r.output
    r = CliRunner().invoke(main, argv + ["--force"])            # afmscan's own earlier output: replaced
    assert r.exit_code == 0, r.output
    (out / "notes.txt").write_text("mine")
    before = _tree(out)
    r = CliRunner().invoke(main, argv + ["--force"])
    assert r.exit_code == 2 and "notes.txt" in r.stderr, r.output
    assert _tree(out) == before


@pytest.mark.parametrize("command", ["image", "compare", "export"])
@pytest.mark.parametrize("out", [".", ""])
def test_the_current_folder_is_never_replaced(tmp_path, monkeypatch, command, out):
    good = _good(tmp_path / "in")
    work = tmp_path / "work"
    work.mkdir()
    (work / "mine.txt").write_text("precious")
    monkeypatch.chdir(work)
    argv = _writers(good, "X")[command]
    argv[argv.index("X")] = out
    r = CliRunner().invoke(main, argv + ["--force"])
    assert r.exit_code == 2, r.output
    assert ("current folder" if out else "empty path") in r.stderr
    assert sorted(os.listdir(work)) == ["mine.txt"] and (work / "mine.txt").read_text() == "precious"


def test_a_folder_holding_the_input_is_never_replaced(tmp_path):
    good = _good(tmp_path / "data", "spec.npy")
    r = CliRunner().invoke(main, ["image", "data/spec.npy", "--out", "data", "--force"] + _FAST_IMAGE)
    assert r.exit_code == 2 and "input of this run" in r.stderr, r.output
    # even when that folder is afmscan's own output (the user saved a specimen into it)
    assert CliRunner().invoke(main, ["image", "data/spec.npy", "--out", "o"] + _FAST_IMAGE).exit_code == 0
    os.replace(good, tmp_path / "o" / "reconstruction.npy")
    r = CliRunner().invoke(main, ["image", "o/reconstruction.npy", "--out", "o", "--force"] + _FAST_IMAGE)
    assert r.exit_code == 2 and "input of this run" in r.stderr, r.output
    assert (tmp_path / "o" / "reconstruction.npy").exists()


@pytest.mark.parametrize("argv", [
    ["image", "{spec}", "--rrd", "{spec}", "--force", "--no-progress", "--no-raster", "--out", "{t}/o"],
    ["convert", "{spec}", "--out", "{spec}", "--force"],
    ["convert", "{spec}", "--out", "{link}", "--force"],
    ["model", "--model", "{model}", "--save", "{model}", "--force"],
], ids=["image --rrd", "convert --out", "convert --out a link to it", "model --save"])
def test_an_input_file_is_never_overwritten(tmp_path, argv):
    from afmscan.stage import npxy100a, save_model

    spec = _good(tmp_path, "spec.npy")
    save_model(npxy100a(), tmp_path / "m.npz")
    (tmp_path / "link.npy").symlink_to(spec)
    before = _tree(tmp_path)
    r = CliRunner().invoke(main, [a.format(spec=spec, t=tmp_path, model=tmp_path / "m.npz", link=tmp_path / "link.npy")
                                  for a in argv])
    assert r.exit_code == 2 and "input of this run" in r.stderr, r.output
    assert _tree(tmp_path) == before


def test_sigterm_between_outputs_says_what_was_kept(tmp_path, monkeypatch):
    """sample --out s.gwy --preview p.png stopped while the preview is drawn: s.gwy is complete and kept,
    and the message says so (it said "no partial outputs were kept")."""
    import afmscan.io.writers as writers

    def terminated(*a, **k):
        os.kill(os.getpid(), signal.SIGTERM)
        raise AssertionError("SIGTERM did not stop the run")

    monkeypatch.setattr(writers, "write_png", terminated)
    r = CliRunner().invoke(main, ["sample", "--shape", "32x32", "--out", "s.gwy", "--preview", "p.png"])
    assert r.exit_code == 143, r.output
    assert "kept" in r.stderr and "s.gwy" in r.stderr and "p.png" not in r.stderr, r.stderr
    assert sorted(os.listdir(tmp_path)) == ["s.gwy"]
    r = CliRunner().invoke(main, ["sample", "--shape", "32x32", "--out", "s.gwy"])
    assert r.exit_code == 2 and "--force" in r.stderr


def test_a_legal_250_character_name_is_written(tmp_path):
    """The hidden temporary beside it is longer than the name: it must be cut, not fail after the run."""
    name = "s" * 246 + ".gwy"
    r = CliRunner().invoke(main, ["sample", "--shape", "32x32", "--out", str(tmp_path / name),
                                  "--preview", str(tmp_path / ("p" * 246 + ".png"))])
    assert r.exit_code == 0, r.output
    assert sorted(os.listdir(tmp_path)) == sorted([name, "p" * 246 + ".png"])
    r = CliRunner().invoke(main, ["image", str(_good(tmp_path / "in")), "--out", str(tmp_path / ("o" * 250))]
                           + _FAST_IMAGE)
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize("exc,words", [
    (PermissionError(errno.EACCES, "Permission denied", "/data/out.png"), ["/data/out.png", "permission"]),
    (FileExistsError(errno.EEXIST, "File exists", "/data/o"), ["/data/o", "exists"]),
    (OSError(errno.ENOSPC, "No space left on device"), ["No space left"]),
    (InputError("/d/s.png exists; not overwriting it (give overwrite=True / --force)"), ["/d/s.png", "--force"]),
    (InputError("[Errno 17] File exists: '/d/x'; give overwrite=True / --force"), ["/d/x", "--force"]),
])
def test_messages_are_the_clis_own_sentences(exc, words):
    msg = _one_line(exc)
    assert "Errno" not in msg and "overwrite=True" not in msg, msg
    assert all(w in msg for w in words), msg


def test_compare_and_export_write_to_a_default_folder_as_image_does(tmp_path, monkeypatch):
    """No --out: afmscan-out/<specimen>-compare/ and afmscan-out/export-c/ in the working folder (image
    writes afmscan-out/<specimen>/); a second run refuses to replace them without --force."""
    monkeypatch.chdir(tmp_path)
    yy, xx = np.mgrid[0:32, 0:32]
    np.save("g.npy", -20e-9 * (((xx % 8) < 4) & ((yy % 8) < 4)))
    r = CliRunner().invoke(main, ["export"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "afmscan-out" / "export-c" / "afmscan_mpc.c").is_file()
    r = CliRunner().invoke(main, ["export"])
    assert r.exit_code == 2 and "--force" in r.output
    r = CliRunner().invoke(main, ["compare", "g.npy", "--size", "1um", "--patterns", "mupath", "--fractions", "0.2",
                                  "--line-rates", "1Hz", "--scheduler", "synchronous", "--quiet", "--cache",
                                  str(tmp_path / "cache")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "afmscan-out" / "g-compare" / "compare.csv").is_file()
