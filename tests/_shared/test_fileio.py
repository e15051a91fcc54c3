"""The one atomic writer: whole or nothing, no clobbering, links at the temporary never followed."""

import os

import pytest

from afmscan._shared.errors import InputError
from afmscan._shared.fileio import (MANIFEST, OutputExistsError, OutputFolderError, atomic_dir, atomic_open,
                                    atomic_path, check_output, write_text)


def test_write_is_whole_or_nothing(tmp_path):
    target = tmp_path / "a.txt"
    with pytest.raises(RuntimeError):
        with atomic_open(target, "w") as fh:
            fh.write("half")
            raise RuntimeError("interrupted")
    assert not target.exists() and os.listdir(tmp_path) == []
    write_text(target, "whole")
    assert target.read_text() == "whole"


def test_existing_file_kept_without_overwrite(tmp_path):
    target = tmp_path / "a.txt"
    write_text(target, "first")
    with pytest.raises(OutputExistsError, match="--force"):
        write_text(target, "second")
    assert target.read_text() == "first"
    write_text(target, "second", overwrite=True)
    assert target.read_text() == "second"
    assert sorted(os.listdir(tmp_path)) == ["a.txt"]


def test_a_file_that_appears_meanwhile_is_not_clobbered(tmp_path):
    target = tmp_path / "a.txt"
    with pytest.raises(OutputExistsError):
        with atomic_open(target, "w") as fh:
            fh.write("loser")
            target.write_text("winner")        # another run got there first
    assert target.read_text() == "winner"
    assert sorted(os.listdir(tmp_path)) == ["a.txt"]


def test_symlink_planted_at_a_temporary_name_is_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    for name in ("out.csv.part", ".out.csv.part", "out.part.csv"):   # the fixed names of old
        os.symlink(victim, tmp_path / name)
    write_text(tmp_path / "out.csv", "data")
    with atomic_path(tmp_path / "out2.csv") as tmp:
        with open(tmp, "w") as fh:
            fh.write("data2")
    assert victim.read_text() == "precious"
    assert (tmp_path / "out.csv").read_text() == "data" and (tmp_path / "out2.csv").read_text() == "data2"


def test_check_output_refusals(tmp_path):
    with pytest.raises(OutputFolderError, match="does not exist"):
        check_output(tmp_path / "missing" / "x.npy")
    (tmp_path / "d").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        check_output(tmp_path / "d", overwrite=True)
    os.symlink(tmp_path / "nowhere", tmp_path / "dangling")
    with pytest.raises(InputError, match="dangling"):
        check_output(tmp_path / "dangling", overwrite=True)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if not os.access(ro, os.W_OK):            # root may write anyway
            with pytest.raises(InputError, match="not writable"):
                check_output(ro / "x.npy")
    finally:
        ro.chmod(0o700)


def test_atomic_dir_whole_refuses_a_second_run_and_replaces_with_overwrite(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(RuntimeError):
        with atomic_dir(out) as tmp:
            open(os.path.join(tmp, "half"), "w").close()
            raise RuntimeError
    assert os.listdir(tmp_path) == []
    with atomic_dir(out) as tmp:
        open(os.path.join(tmp, "first"), "w").close()
    with pytest.raises(OutputExistsError):
        with atomic_dir(out) as tmp:
            pass
    with pytest.raises(OutputExistsError):          # the folder appears while the second run writes
        with atomic_dir(tmp_path / "race") as tmp:
            (tmp_path / "race").mkdir()
            (tmp_path / "race" / "winner").touch()
            open(os.path.join(tmp, "loser"), "w").close()
    assert os.listdir(tmp_path / "race") == ["winner"]
    with atomic_dir(out, overwrite=True) as tmp:
        open(os.path.join(tmp, "second"), "w").close()
    assert sorted(os.listdir(out)) == [MANIFEST, "second"]
    assert sorted(os.listdir(tmp_path)) == ["race", "run"]


def test_atomic_dir_over_a_symlinked_folder_keeps_the_target(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (real / "kept").touch()
    os.symlink(real, tmp_path / "link")
    with atomic_dir(tmp_path / "link", overwrite=True) as tmp:
        open(os.path.join(tmp, "new"), "w").close()
    assert not os.path.islink(tmp_path / "link") and sorted(os.listdir(tmp_path / "link")) == [MANIFEST, "new"]
    assert os.listdir(real) == ["kept"]
    assert sorted(os.listdir(tmp_path)) == ["link", "real"]       # no .old-* left behind


@pytest.mark.parametrize("other_thread", [False, True])
@pytest.mark.parametrize("kind", ["dir", "file", "path"])
def test_a_signal_the_moment_the_temporary_appears_leaves_nothing(tmp_path, monkeypatch, kind, other_thread):
    """SIGTERM (an exception in the CLI) landing right after mkdtemp/mkstemp made the temporary,
    before the writer holds its name, still removes it (it leaked under load before) -- also
    with another thread alive (a progress bar's), which a signal mask of this thread misses."""
    import signal
    import tempfile
    import threading

    if other_thread:
        stop = threading.Event()
        threading.Thread(target=stop.wait, args=(30,), daemon=True).start()

    from afmscan._shared import fileio

    name = {"dir": "mkdtemp", "file": "mkstemp", "path": "mkdtemp"}[kind]
    real = getattr(tempfile, name)

    def make_then_signal(*a, **k):
        made = real(*a, **k)
        os.kill(os.getpid(), signal.SIGTERM)           # arrives before the caller has the name
        return made

    def handler(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)
    monkeypatch.setattr(fileio.tempfile, name, make_then_signal)
    try:
        with pytest.raises(KeyboardInterrupt):
            if kind == "dir":
                with fileio.atomic_dir(tmp_path / "out"):
                    pass
            elif kind == "file":
                with fileio.atomic_open(tmp_path / "out.txt", "w") as fh:
                    fh.write("x")
            else:
                with fileio.atomic_path(tmp_path / "out.bin") as p:
                    open(p, "wb").close()
    finally:
        signal.signal(signal.SIGTERM, old)
        if other_thread:
            stop.set()
    assert list(tmp_path.iterdir()) == []
