"""What --force (``overwrite=True``) may replace: afmscan's own output only, never an input,
the current folder or a folder holding an input; output names checked before any work."""

import json
import os

import pytest

from afmscan._shared.errors import InputError
from afmscan._shared.fileio import (MANIFEST, OutputExistsError, atomic_dir, atomic_open, atomic_path, check_output,
                                    kept_outputs, protect_input, run_scope, write_text)


def _own(folder, *names):
    """A folder afmscan wrote (through atomic_dir), holding ``names``."""
    with atomic_dir(folder) as tmp:
        for n in names:
            os.makedirs(os.path.dirname(os.path.join(tmp, n)), exist_ok=True)
            write_text(os.path.join(tmp, n), n)
    return folder


def test_atomic_dir_leaves_a_manifest_of_what_it_wrote(tmp_path):
    _own(tmp_path / "o", "a.txt", "sub/b.txt")
    data = json.loads((tmp_path / "o" / MANIFEST).read_text())
    assert data["written_by"] == "afmscan"
    assert set(data["files"]) == {"a.txt", "sub/", "sub/b.txt"}


def test_force_replaces_afmscan_own_folder(tmp_path):
    _own(tmp_path / "o", "a.txt", "sub/b.txt")
    with pytest.raises(OutputExistsError, match="--force"):
        check_output(tmp_path / "o", kind="folder")
    with atomic_dir(tmp_path / "o", overwrite=True) as tmp:
        write_text(os.path.join(tmp, "c.txt"), "new")
    assert sorted(os.listdir(tmp_path / "o")) == [MANIFEST, "c.txt"]


@pytest.mark.parametrize("spoil", ["no manifest", "foreign file", "foreign folder", "bad manifest"])
def test_force_never_replaces_a_folder_holding_anything_else(tmp_path, spoil):
    out = _own(tmp_path / "o", "a.txt")
    if spoil == "no manifest":
        (out / MANIFEST).unlink()
    elif spoil == "foreign file":
        (out / "mine.txt").write_text("precious")
    elif spoil == "foreign folder":
        (out / "mine").mkdir()
        (out / "mine" / "thesis.tex").write_text("precious")
    else:
        (out / MANIFEST).write_text('{"files": ["mine.txt"]}')     # not afmscan's
        (out / "mine.txt").write_text("precious")
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    with pytest.raises(InputError, match="not even --force"):
        check_output(out, overwrite=True, kind="folder", name="--out")
    with pytest.raises(InputError, match="not even --force"):
        with atomic_dir(out, overwrite=True) as tmp:
            write_text(os.path.join(tmp, "x"), "x")
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
    assert sorted(os.listdir(tmp_path)) == ["o"]


def test_a_file_added_during_the_run_stops_the_replacement(tmp_path):
    out = _own(tmp_path / "o", "a.txt")
    with pytest.raises(InputError, match="mine.txt"):
        with atomic_dir(out, overwrite=True) as tmp:
            (out / "mine.txt").write_text("saved while the run was going")
            write_text(os.path.join(tmp, "x"), "x")
    assert (out / "mine.txt").read_text() == "saved while the run was going"
    assert sorted(os.listdir(tmp_path)) == ["o"]


def test_the_current_folder_and_its_ancestors_are_never_replaced(tmp_path, monkeypatch):
    out = _own(tmp_path / "o", "a.txt")
    (out / "sub").mkdir()
    for cwd in (out, out / "sub"):
        monkeypatch.chdir(cwd)
        for path in (".", str(out)) if cwd == out else ("..", str(out)):
            with pytest.raises(InputError, match="current folder"):
                check_output(path, overwrite=True, kind="folder")
    assert (out / "a.txt").exists()


def test_a_folder_holding_an_input_is_never_replaced(tmp_path):
    out = _own(tmp_path / "o", "spec.png")
    with pytest.raises(InputError, match="input of this run"):
        check_output(out, overwrite=True, kind="folder", inputs=[out / "spec.png"])
    with run_scope("afmscan test"):
        protect_input(out / "spec.png")
        with pytest.raises(InputError, match="input of this run"):
            with atomic_dir(out, overwrite=True) as tmp:
                write_text(os.path.join(tmp, "x"), "x")
    assert (out / "spec.png").read_text() == "spec.png"


@pytest.mark.parametrize("how", ["same path", "symbolic link", "hard link"])
def test_an_input_file_is_never_overwritten(tmp_path, how):
    spec = tmp_path / "spec.png"
    spec.write_text("the specimen")
    target = tmp_path / "out.png"
    if how == "same path":
        target = spec
    elif how == "symbolic link":
        target.symlink_to(spec)
    else:
        os.link(spec, target)
    with run_scope():
        protect_input(spec)
        with pytest.raises(InputError, match="input of this run"):
            write_text(target, "the recording", overwrite=True)
        with pytest.raises(InputError, match="input of this run"):
            with atomic_path(target, overwrite=True) as tmp:
                open(tmp, "w").close()
    with pytest.raises(InputError, match="input of this run"):
        check_output(target, overwrite=True, inputs=[str(spec)])
    assert spec.read_text() == "the specimen"


def test_a_legal_long_name_works_and_a_too_long_one_is_refused_up_front(tmp_path):
    name = "n" * 246 + ".txt"                       # 250 bytes: legal; its temporary name must be too
    write_text(tmp_path / name, "x")
    with atomic_path(tmp_path / ("p" * 246 + ".rrd")) as tmp:
        open(tmp, "w").close()
    _own(tmp_path / ("d" * 250), "a.txt")
    with atomic_dir(tmp_path / ("d" * 250), overwrite=True) as tmp:
        write_text(os.path.join(tmp, "b.txt"), "b")
    assert (tmp_path / name).read_text() == "x" and (tmp_path / ("p" * 246 + ".rrd")).exists()
    with pytest.raises(InputError, match="too long"):
        check_output(tmp_path / ("n" * 256), name="--out")
    with pytest.raises(InputError, match="too long"):
        check_output(tmp_path / ("n" * 256), kind="folder", parents=True)
    assert sorted(os.listdir(tmp_path)) == sorted([name, "p" * 246 + ".rrd", "d" * 250])


def test_the_empty_path_is_refused(tmp_path):
    with pytest.raises(InputError, match="--out: an empty path"):
        check_output("", kind="folder", name="--out")


def test_missing_parents_are_made_at_write_time_only(tmp_path):
    out = tmp_path / "a" / "b" / "c"
    check_output(out, kind="folder", parents=True)
    assert os.listdir(tmp_path) == []
    with pytest.raises(RuntimeError):
        with atomic_dir(out, parents=True):
            raise RuntimeError("the run failed")
    assert os.listdir(tmp_path) == []               # the parents made for it are gone again
    with atomic_dir(out, parents=True) as tmp:
        write_text(os.path.join(tmp, "x"), "x")
    assert (out / "x").read_text() == "x"
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="not a folder"):
        check_output(tmp_path / "file" / "d" / "o", kind="folder", parents=True)


def test_kept_outputs_are_the_declared_outputs_published(tmp_path):
    with run_scope():
        check_output(tmp_path / "s.gwy", name="--out")
        check_output(tmp_path / "p.png", name="--preview")
        write_text(tmp_path / "cache.json", "not declared")
        write_text(tmp_path / "s.gwy", "done")
        assert kept_outputs() == [str(tmp_path / "s.gwy")]
        with atomic_open(tmp_path / "p.png", "w") as fh:
            fh.write("done")
        assert kept_outputs() == [str(tmp_path / "s.gwy"), str(tmp_path / "p.png")]
    with run_scope():
        assert kept_outputs() == []
