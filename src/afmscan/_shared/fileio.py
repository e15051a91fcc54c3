"""The one way afmscan writes files: whole or not at all, never over what the user had.

Every output goes to a unique temporary name in the target's own folder, created with
``O_EXCL`` (:func:`tempfile.mkstemp` / :func:`tempfile.mkdtemp`, so a link planted there is
never followed), is flushed and ``fsync``-ed, and is then published in one step:

* with ``overwrite=False`` by :func:`os.link` (files) or :func:`os.rename` (folders), which
  fail if the target appeared meanwhile: of two runs racing for one name, the second is
  refused instead of silently replacing the first;
* with ``overwrite=True`` by :func:`os.replace`.

On any error (or Ctrl-C, or SIGTERM turned into an exception by the CLI) the temporary is
removed. :func:`check_output` is the same guard, for checking every output path *before*
long work starts.

What ``overwrite`` (``--force``) may replace is decided here and nowhere else:

* a file: an existing regular file, unless it is an input of the run;
* a folder: only one afmscan wrote (:func:`atomic_dir` leaves :data:`MANIFEST` in it, listing
  what it wrote) that holds nothing beyond what that manifest lists; never the current folder
  or a folder that holds it, nor a folder that holds an input of the run. (A symbolic link
  at the folder's name is replaced itself; its target is kept untouched.)

The inputs of a run are the paths given to :func:`protect_input` inside :func:`run_scope`
(the CLI registers every file it reads) plus any passed as ``inputs=``.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import signal
import tempfile
import threading
from pathlib import Path

from .errors import InputError
from importlib import metadata

__all__ = ["OutputExistsError", "OutputFolderError", "MANIFEST", "check_output", "atomic_open", "atomic_path",
           "atomic_dir", "write_bytes", "write_text", "run_scope", "protect_input", "kept_outputs", "OUT_ROOT",
           "default_output_dir"]

#: Where a command writes when it is given no ``--out``: a folder of this name in the working directory.
OUT_ROOT = "afmscan-out"


def default_output_dir(name):
    """``afmscan-out/<name>``: the one rule for a command's output folder when none is given.

    Examples
    --------
    >>> default_output_dir("sample")
    'afmscan-out/sample'
    """
    return os.path.join(OUT_ROOT, str(name) or "out")

#: The file :func:`atomic_dir` leaves in every folder it writes: what afmscan wrote there.
MANIFEST = ".afmscan-manifest.json"

#: Longest name part of a hidden temporary (its random part and suffix are added): short enough
#: that the temporary of a legal 255-byte name is legal too.
_TMP_NAME_BYTES = 64


class _Run:
    """What the current command reads (never overwritten) and what it has published so far."""

    def __init__(self, command=None):
        self.command = command
        self.inputs = []            # real paths
        self.declared = set()       # real paths of the outputs checked up front with an option name
        self.published = []         # of those, the ones published so far, in order


_RUN = _Run()


@contextlib.contextmanager
def run_scope(command=None):
    """One command's run: its inputs are protected and what it publishes is noted (the CLI's).

    Parameters
    ----------
    command : str, optional
        The command's name, written into the manifests of the folders it writes.
    """
    global _RUN
    old, _RUN = _RUN, _Run(command)
    try:
        yield _RUN
    finally:
        _RUN = old


def protect_input(path):
    """Note ``path`` as an input of the current run: no output may replace it or a folder holding it."""
    if path is not None and os.fspath(path) != "":
        _RUN.inputs.append(os.path.realpath(os.fspath(path)))


def kept_outputs():
    """The declared outputs of the current run that were published and still exist (for messages)."""
    return [p for p in _RUN.published if os.path.lexists(p)]


def _note_published(path):
    real = os.path.realpath(os.fspath(path))
    if real in _RUN.declared and real not in _RUN.published:
        _RUN.published.append(real)


def _tmp_prefix(p, tag=""):
    """``.NAME.`` (the name cut to :data:`_TMP_NAME_BYTES`) for a temporary beside ``p``."""
    name = p.name
    while len(os.fsencode(name)) > _TMP_NAME_BYTES:
        name = name[:-1]
    return f".{name}.{tag}"


@contextlib.contextmanager
def _signals_deferred():
    """Hold SIGINT and SIGTERM back while a temporary is created and its name bound.

    The CLI turns both into exceptions; one landing after ``mkdtemp``/``mkstemp`` made the
    temporary but before the caller holds its name would leak it (seen under load: SIGTERM
    sent the moment the folder appeared). Python runs signal handlers in the main thread
    whatever thread the kernel delivered the signal to, so for the few statements of the
    block the handlers are swapped for one that only notes the signal; the original handlers
    are put back and the noted signals raised again when the block ends, by which time the
    caller's clean-up knows the name. (Blocking the signal with ``pthread_sigmask`` would not
    do: it holds it back for this thread only, and another thread, e.g. a progress bar's,
    takes it.) A no-op off the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted = []
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(sig)
        if handler is None or handler == signal.SIG_IGN:      # not set from Python, or ignored
            continue
        old[sig] = handler
        signal.signal(sig, lambda signum, frame: noted.append(signum))
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        for sig in noted:
            signal.raise_signal(sig)


class OutputExistsError(InputError, FileExistsError):
    """The output exists and overwriting was not asked for."""


class OutputFolderError(InputError, FileNotFoundError):
    """The folder an output goes into does not exist."""


def _umask():
    old = os.umask(0)
    os.umask(old)
    return old


def _name_max(folder):
    try:
        return os.pathconf(folder, "PC_NAME_MAX"), os.pathconf(folder, "PC_PATH_MAX")
    except (OSError, ValueError):
        return 255, 4096


def _check_length(p, what, folder):
    """Refuse a name the file system cannot hold, before any work (not a raw ``[Errno 36]`` after it)."""
    name_max, path_max = _name_max(folder)
    for part in p.parts:
        n = len(os.fsencode(part))
        if n > name_max:
            raise InputError(f"{what}: the name {part[:40]}... is too long ({n} bytes; this file system allows at "
                             f"most {name_max}): choose a shorter name")
    n = len(os.fsencode(os.path.abspath(p)))
    if n >= path_max:
        raise InputError(f"{what}: the path is too long ({n} bytes; this file system allows at most "
                         f"{path_max - 1}): choose a shorter path")


def _existing_ancestor(parent, what):
    """The nearest existing folder above a missing ``parent`` (refused if a file is in the way)."""
    a = parent
    while not a.exists() and not a.is_symlink():
        a = a.parent
    if not a.is_dir():
        raise InputError(f"{what}: {a} is not a folder, so the folder {parent} cannot be made there")
    return a


def _is_input(p, inputs):
    real = os.path.realpath(p)
    for inp in inputs:
        if real == inp:
            return True
        with contextlib.suppress(OSError):
            if os.path.samefile(p, inp):
                return True
    return False


def _inputs(extra):
    return list(_RUN.inputs) + [os.path.realpath(os.fspath(i)) for i in (extra or ()) if i is not None]


def _read_manifest(folder):
    """The set of relative paths the manifest of ``folder`` lists, or None if it has none (or a bad one)."""
    m = os.path.join(folder, MANIFEST)
    if os.path.islink(m) or not os.path.isfile(m) or os.path.getsize(m) > (16 << 20):
        return None
    try:
        with open(m, encoding="utf-8") as fh:
            data = json.load(fh)
        files = data["files"]
        if data.get("written_by") != "afmscan" or not all(isinstance(f, str) for f in files):
            return None
        return set(files)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _foreign_entry(folder, listed):
    """The first entry of ``folder`` its manifest does not list (None if there is none)."""
    for root, dirs, files in os.walk(folder):
        for n in sorted(dirs) + sorted(files):
            rel = os.path.relpath(os.path.join(root, n), folder)
            if rel == MANIFEST:
                continue
            if rel not in listed and (rel + "/") not in listed:
                return rel
    return None


def _check_folder_replaceable(p, what, inputs, overwrite):
    """Refuse to replace a folder that is not afmscan's own earlier output (see the module's rule)."""
    if p.is_symlink():                  # only the link is replaced; its target is kept untouched
        if not overwrite:
            raise OutputExistsError(f"{what} exists; use --force to replace it")
        return
    real = os.path.realpath(p)
    cwd = os.path.realpath(os.getcwd())
    if cwd == real or cwd.startswith(real.rstrip(os.sep) + os.sep):
        raise InputError(f"{what} is the current folder or holds it; afmscan never replaces it, even with "
                         f"--force: give a new folder name")
    for inp in inputs:
        if inp.startswith(real.rstrip(os.sep) + os.sep):
            raise InputError(f"{what} holds {inp}, an input of this run; afmscan never replaces it, even with "
                             f"--force: give a new folder name")
    listed = _read_manifest(p)
    if listed is None:
        raise InputError(f"{what} exists and was not written by afmscan (it has no {MANIFEST}), so not even --force "
                         f"replaces it: give a new folder name or remove it yourself")
    foreign = _foreign_entry(p, listed)
    if foreign is not None:
        raise InputError(f"{what} holds {foreign}, which afmscan did not write there, so not even --force replaces "
                         f"it: give a new folder name or move that away")
    if not overwrite:
        raise OutputExistsError(f"{what} exists (an earlier run's output); use --force to replace it")


def check_output(path, *, overwrite=False, kind="file", name=None, inputs=(), parents=False):
    """Refuse an output path that cannot be written, before any work is done.

    Parameters
    ----------
    path : str or os.PathLike
    overwrite : bool
        Whether an existing output may be replaced (``--force``): a file unless it is an
        input; a folder only if afmscan wrote it and it holds nothing else (module docstring).
    kind : {"file", "folder"}
        What will be written there.
    name : str, optional
        The option that gave the path, for the message (e.g. ``"--out"``). A path checked with
        a name is a declared output of the run (:func:`kept_outputs`).
    inputs : sequence of path, optional
        Inputs of the run besides those given to :func:`protect_input`.
    parents : bool
        Whether missing folders above it may be made (at write time, by :func:`atomic_dir`).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    OutputExistsError
        If the path exists and ``overwrite`` is False.
    OutputFolderError
        If its folder does not exist (and ``parents`` is False).
    InputError
        If the path is empty or too long, its folder is not writable, it is of the wrong kind
        (a folder where a file goes, or the reverse) or a dangling link, or ``overwrite`` may
        not replace it.
    """
    if path is None or os.fspath(path) == "":
        raise InputError(f"{name or 'the output'}: an empty path is not a file or folder name")
    p = Path(os.fspath(path))
    what = f"{name} {p}" if name else str(p)
    parent = p.parent if str(p.parent) else Path(".")
    if parents and not parent.is_dir():
        writable = _existing_ancestor(parent, what)
    elif not parent.is_dir():
        raise OutputFolderError(f"{what}: the folder {parent} does not exist; create it first")
    else:
        writable = parent
    _check_length(p, what, writable)
    if not os.access(writable, os.W_OK | os.X_OK):
        raise InputError(f"{what}: the folder {writable} is not writable; choose a folder you may write to")
    ins = _inputs(inputs)
    if kind == "file" and os.path.lexists(p) and _is_input(p, ins):
        raise InputError(f"{what} is an input of this run; afmscan never overwrites an input, even with --force: "
                         f"give another name")
    if p.is_symlink() and not p.exists():
        raise InputError(f"{what} is a dangling symbolic link; remove it or choose another name")
    if p.exists():
        if kind == "file" and p.is_dir():
            raise InputError(f"{what} is a folder; give a file name")
        if kind == "file" and not p.is_file():     # a device, FIFO or socket: never replaced, even with --force
            raise InputError(f"{what} is not a regular file (a device, pipe or socket); give a file name")
        if kind == "folder" and not p.is_dir():
            raise InputError(f"{what} is a file; give a folder name")
        if kind == "folder":
            _check_folder_replaceable(p, what, ins, overwrite)
        elif not overwrite:
            raise OutputExistsError(f"{what} exists; use --force to overwrite it")
    if name:
        _RUN.declared.add(os.path.realpath(p))
    return p


def _publish_file(tmp, path, overwrite):
    if overwrite:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)              # fails if path exists: never clobbers
    except FileExistsError:
        raise OutputExistsError(f"{path} appeared while it was being written; not overwriting it") from None
    except OSError as exc:              # a file system without hard links: check, then rename
        if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        if os.path.lexists(path):
            raise OutputExistsError(f"{path} appeared while it was being written; not overwriting it") from None
        os.rename(tmp, path)
        return
    os.unlink(tmp)


def _fsync_dir(folder):
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_open(path, mode="wb", *, overwrite=False, encoding=None, newline=None):
    """Open ``path`` for writing through a unique temporary file; publish it on success.

    Parameters
    ----------
    path : str or os.PathLike
    mode : {"wb", "w"}
    overwrite : bool
        Replace an existing file (default: raise :class:`OutputExistsError`).
    encoding, newline : optional
        As for :func:`open` in text mode.

    Yields
    ------
    file object
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_open writes with mode 'w' or 'wb', not {mode!r}")
    p = check_output(path, overwrite=overwrite)
    parent = p.parent if str(p.parent) else Path(".")
    tmp = None
    try:
        with _signals_deferred():
            fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(p), suffix=".tmp", dir=parent)
        kw = {} if mode == "wb" else {"encoding": encoding or "utf-8", "newline": newline}
        with os.fdopen(fd, mode, **kw) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        _publish_file(tmp, p, overwrite)
        _note_published(p)
        _fsync_dir(parent)
    except BaseException:
        if tmp is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_path(path, *, overwrite=False):
    """A temporary *path* for writers that want a file name (Rerun, some libraries).

    The name lies in a fresh private folder (mode 0700, made by :func:`tempfile.mkdtemp`)
    beside ``path`` and keeps its extension; what the writer leaves there is published as
    ``path`` when the block ends without error.
    """
    p = check_output(path, overwrite=overwrite)
    parent = p.parent if str(p.parent) else Path(".")
    tmpdir = None
    try:
        with _signals_deferred():
            tmpdir = tempfile.mkdtemp(prefix=_tmp_prefix(p), suffix=".tmp", dir=parent)
        tmp = os.path.join(tmpdir, p.name)
        yield tmp
        if not os.path.isfile(tmp) or os.path.islink(tmp):
            raise OSError(errno.ENOENT, "the writer produced no file", tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        _publish_file(tmp, p, overwrite)
        _note_published(p)
        _fsync_dir(parent)
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)


def _version():
    try:
        return metadata.version("afmscan")
    except metadata.PackageNotFoundError:
        return "unknown"


def _write_manifest(tmp):
    """List every file and folder of ``tmp`` in its :data:`MANIFEST` (what afmscan wrote there)."""
    listed = []
    for root, dirs, files in os.walk(tmp):
        rel = os.path.relpath(root, tmp)
        listed += [os.path.normpath(os.path.join(rel, d)) + "/" for d in dirs]
        listed += [os.path.normpath(os.path.join(rel, f)) for f in files]
    data = {"written_by": "afmscan", "version": _version(), "command": _RUN.command, "files": sorted(listed)}
    write_text(os.path.join(tmp, MANIFEST), json.dumps(data, indent=1) + "\n")


def _make_parents(folder):
    """Make the missing folders down to ``folder``; returns those made, deepest last."""
    missing = []
    f = Path(folder)
    while not f.exists():
        missing.append(f)
        f = f.parent
    for m in reversed(missing):
        os.mkdir(m)
    return list(reversed(missing))


def _remove_made(made):
    for m in reversed(made):
        with contextlib.suppress(OSError):
            os.rmdir(m)


@contextlib.contextmanager
def atomic_dir(path, *, overwrite=False, inputs=(), parents=False):
    """Build an output folder in a temporary folder beside it, then rename it into place.

    The folder gets a :data:`MANIFEST` listing what was written. Without ``overwrite`` the
    rename fails if the folder appeared meanwhile (a second run on the same ``--out`` is
    refused, the first run's files stay). With ``overwrite`` an existing folder that afmscan
    wrote and that holds nothing else (checked again before it goes) is moved aside, the new
    one renamed in, and the old one removed; a link at the name is replaced, its target kept.

    Parameters
    ----------
    path : str or os.PathLike
    overwrite : bool
    inputs : sequence of path, optional
        Inputs of the run (never inside the folder replaced); as for :func:`check_output`.
    parents : bool
        Make missing folders above ``path`` now (they are removed again if the write fails).

    Yields
    ------
    str
        The temporary folder to fill.
    """
    p = check_output(path, overwrite=overwrite, kind="folder", inputs=inputs, parents=parents)
    p = Path(os.path.abspath(p))
    tmp = None
    made = []
    try:
        made = _make_parents(p.parent) if parents else []
        with _signals_deferred():
            tmp = tempfile.mkdtemp(prefix=_tmp_prefix(p), suffix=".tmp", dir=p.parent)
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        _write_manifest(tmp)
        for root, _, files in os.walk(tmp):
            for f in files:
                with open(os.path.join(root, f), "rb+") as fh:
                    os.fsync(fh.fileno())
        if os.path.lexists(p):
            if not overwrite:
                raise OutputExistsError(f"{p} appeared while the run was writing; not replacing it")
            check_output(p, overwrite=True, kind="folder", inputs=inputs)   # still afmscan's own, nothing added
            old = tempfile.mkdtemp(prefix=_tmp_prefix(p, "old-"), dir=p.parent)
            aside = os.path.join(old, p.name)
            os.replace(p, aside)
            os.replace(tmp, p)
            if os.path.islink(aside):
                os.unlink(aside)
            shutil.rmtree(old, ignore_errors=True)
        else:
            try:
                os.rename(tmp, p)
            except OSError as exc:
                if exc.errno in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR):
                    raise OutputExistsError(f"{p} appeared while the run was writing; "
                                            f"not replacing it") from None
                raise
        _note_published(p)
        _fsync_dir(p.parent)
    except BaseException:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        _remove_made(made)
        raise


def write_bytes(path, data, *, overwrite=False):
    """Write ``data`` (bytes) to ``path`` atomically; returns the path."""
    with atomic_open(path, "wb", overwrite=overwrite) as fh:
        fh.write(data)
    return Path(path)


def write_text(path, text, *, overwrite=False):
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_open(path, "w", overwrite=overwrite) as fh:
        fh.write(text)
    return Path(path)
