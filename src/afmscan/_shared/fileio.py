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
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import tempfile
import threading
from pathlib import Path

from .errors import InputError

__all__ = ["OutputExistsError", "OutputFolderError", "check_output", "atomic_open", "atomic_path", "atomic_dir",
           "write_bytes", "write_text"]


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


def check_output(path, *, overwrite=False, kind="file", name=None):
    """Refuse an output path that cannot be written, before any work is done.

    Parameters
    ----------
    path : str or os.PathLike
    overwrite : bool
        Whether an existing output may be replaced (``--force``).
    kind : {"file", "folder"}
        What will be written there.
    name : str, optional
        The option that gave the path, for the message (e.g. ``"--out"``).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    OutputExistsError
        If the path exists and ``overwrite`` is False.
    OutputFolderError
        If its folder does not exist.
    InputError
        If its folder is not writable, or the path is of the wrong kind
        (a folder where a file goes, or the reverse), or a dangling link.
    """
    p = Path(os.fspath(path))
    what = f"{name} {p}" if name else str(p)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputFolderError(f"{what}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{what}: the folder {parent} is not writable")
    if p.is_symlink() and not p.exists():
        raise InputError(f"{what} is a dangling symbolic link; remove it or choose another name")
    if p.exists():
        if kind == "file" and p.is_dir():
            raise InputError(f"{what} is a folder; give a file name")
        if kind == "file" and not p.is_file():     # a device, FIFO or socket: never replaced, even with --force
            raise InputError(f"{what} is not a regular file (a device, pipe or socket); give a file name")
        if kind == "folder" and not p.is_dir():
            raise InputError(f"{what} is a file; give a folder name")
        if not overwrite:
            raise OutputExistsError(f"{what} exists; use --force to overwrite it")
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
            fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=parent)
        kw = {} if mode == "wb" else {"encoding": encoding or "utf-8", "newline": newline}
        with os.fdopen(fd, mode, **kw) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        _publish_file(tmp, p, overwrite)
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
            tmpdir = tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".tmp", dir=parent)
        tmp = os.path.join(tmpdir, p.name)
        yield tmp
        if not os.path.isfile(tmp) or os.path.islink(tmp):
            raise OSError(errno.ENOENT, "the writer produced no file", tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        _publish_file(tmp, p, overwrite)
        _fsync_dir(parent)
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)


@contextlib.contextmanager
def atomic_dir(path, *, overwrite=False):
    """Build an output folder in a temporary folder beside it, then rename it into place.

    Without ``overwrite`` the rename fails if the folder appeared meanwhile (a second run on
    the same ``--out`` is refused, the first run's files stay). With ``overwrite`` an existing
    folder (or a link to one: the link is replaced, its target kept) is moved aside, the new
    one renamed in, and the old one removed.

    Yields
    ------
    str
        The temporary folder to fill.
    """
    p = check_output(path, overwrite=overwrite, kind="folder")
    p = Path(os.path.abspath(p))
    tmp = None
    try:
        with _signals_deferred():
            tmp = tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        for root, _, files in os.walk(tmp):
            for f in files:
                with open(os.path.join(root, f), "rb+") as fh:
                    os.fsync(fh.fileno())
        if os.path.lexists(p):
            if not overwrite:
                raise OutputExistsError(f"{p} appeared while the run was writing; not replacing it")
            old = tempfile.mkdtemp(prefix=f".{p.name}.old-", dir=p.parent)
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
        _fsync_dir(p.parent)
    except BaseException:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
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
