"""A small on-disk cache of arrays for results that are slow to compute and never change for
the same inputs (the inverse-optimal weights of a stage axis: two SDPs, ~1 s).

Keys are portable: :func:`cache_key` hashes what a user gave (names, options, file bytes,
integers) exactly, and refuses computed float arrays, whose last bits differ from one CPU or
BLAS code path to another; those enter a key only through :func:`quantize` (values rounded to a
stated fraction of their largest magnitude), so another machine computes the same key. A key
that still differs (a value within a last bit of a rounding boundary) only means a miss: the
result is recomputed, never taken from an entry that is not valid for the input. What an entry
holds is checked by its user before it is trusted (e.g. the inverse-optimal weights by
:func:`afmscan.control.inverse_optimal.check_weights`).

Entries are ``.npz`` files (no pickles) in ``$AFMSCAN_CACHE_DIR``, else
``$XDG_CACHE_HOME/afmscan``, else ``~/.cache/afmscan``, one sub-folder per kind, named by a
SHA-256 key of everything the result depends on (the caller includes its code's version). An
entry also holds the digest of its own arrays: a damaged or foreign file is ignored and
recomputed, never trusted. Writing is best effort through the atomic writer (a read-only home
folder just means no cache). ``AFMSCAN_NO_CACHE=1`` turns it off.

Every cache entry (these and the sweep results of :mod:`afmscan._shared.sweeps`) is read
through :func:`read_entry`: only a regular file, not a link (``O_NOFOLLOW``), opened without
blocking (a FIFO cannot hang the run), of at most :func:`entry_limit_bytes`, read with that
bound. Anything else is ignored with a one-line warning (logger ``afmscan.cache``) and the
result recomputed.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import stat

import numpy as np

from .budget import format_bytes, max_memory_bytes
from .fileio import atomic_open
from .errors import InputError
from .npz import npz_headers
import ast

__all__ = ["cache_dir", "cache_key", "quantize", "load_arrays", "store_arrays", "source_digest", "read_entry",
           "entry_limit_bytes", "replaceable_entry"]

_log = logging.getLogger("afmscan.cache")
#: The share of the memory budget one cache entry may take on disk (its decoded form is larger).
_ENTRY_SHARE = 8


def cache_dir():
    """The afmscan cache folder (see the module docstring); not created here."""
    if os.environ.get("AFMSCAN_CACHE_DIR"):
        return os.environ["AFMSCAN_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "afmscan")


def _enabled():
    return os.environ.get("AFMSCAN_NO_CACHE", "").strip() not in ("1", "true", "yes")


class Quantized(tuple):
    """A float array reduced to a portable key part (see :func:`quantize`)."""


def quantize(a, rel=1e-4):
    """A portable key part for a computed float array: its values rounded to ``rel`` of the largest.

    Parameters
    ----------
    a : array_like of float
    rel : float
        The rounding step as a fraction of ``max |a|`` (1e-4: four significant digits of the
        largest value; smaller values keep the same absolute step, so values that are zero to
        rounding, e.g. a structurally zero entry computed as 1e-18, give 0 on every machine).

    Returns
    -------
    Quantized
        ``(shape, scale, integers)``: the scale (``max |a|``) to four significant digits and
        ``round(a / (rel scale))`` as bytes of int64. Two arrays that differ by less than
        ``rel / 2`` of their largest value give the same part unless a value sits within that
        difference of a rounding boundary (for a relative change ``d`` of the values, a chance of
        about ``2 d / rel`` per value); such a flip is only a cache miss.

    Examples
    --------
    >>> quantize([1.0, 0.5]) == quantize([1.0 + 1e-13, 0.5 - 1e-13])
    True
    """
    a = np.asarray(a, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError("quantize needs finite values")
    peak = float(np.max(np.abs(a))) if a.size else 0.0
    if peak == 0.0:
        return Quantized((a.shape, "0", b""))
    scale = float(f"{peak:.4g}")
    ints = np.rint(a / (rel * scale)).astype(np.int64)
    return Quantized((a.shape, f"{scale:.4g}:{rel:g}", ints.tobytes()))


def cache_key(*parts):
    """SHA-256 hex of the parts: integer/bool arrays by dtype, shape and bytes; anything else by ``repr``.

    Float arrays are refused: computed floats are not portable key parts (their last bits depend
    on the CPU); pass them through :func:`quantize`, or hash the input they came from.
    """
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            if p.dtype.kind in "fc":
                raise TypeError("cache_key: a float array is not a portable key part; use quantize()")
            a = np.ascontiguousarray(p)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(p).encode())
        h.update(b"\x00")
    return h.hexdigest()


def source_digest(*paths, docstrings=True):
    """SHA-256 (16 hex digits) of source files: a cache key part that changes when the code does.

    ``docstrings=False``: of the Python files' syntax trees with every docstring removed, so that
    comments, blank lines and documentation do not change it; any code does.

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> a, b = os.path.join(d, "a.py"), os.path.join(d, "b.py")
    >>> _ = open(a, "w").write("def f():\\n    'Doc.'\\n    return 1  # note\\n")
    >>> _ = open(b, "w").write("def f():\\n    return 1\\n")
    >>> source_digest(a) == source_digest(b), source_digest(a, docstrings=False) == source_digest(b, docstrings=False)
    (False, True)
    """
    h = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as fh:
            data = fh.read()
        h.update(data if docstrings else _code_only(data))
    return h.hexdigest()[:16]


def _code_only(source):
    """The syntax tree of Python ``source`` without its docstrings, as bytes."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree).encode()


def _digest(arrays):
    """Integrity digest of an entry's own arrays (their exact bytes: a check that the file holds
    what was written, not a key)."""
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}\x00{a.dtype.str}{a.shape}\x00".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _path(kind, key):
    return os.path.join(cache_dir(), kind, f"{key}.npz")


def entry_limit_bytes():
    """The largest cache entry read back: an eighth of the memory budget (512 MiB at 4 GiB)."""
    return max_memory_bytes() // _ENTRY_SHARE


def _refuse(path, why):
    _log.warning("afmscan: warning: ignoring the cache entry %s (%s); recomputing it", path, why)
    return None


def read_entry(path, max_bytes=None):
    """The bytes of the cache entry at ``path``, or None when it is absent or refused.

    Refused, with a one-line warning: a link, a FIFO, a device, a folder or anything else that
    is not a regular file, a file larger than ``max_bytes`` (default :func:`entry_limit_bytes`),
    or one that cannot be read. Nothing is read beyond ``max_bytes``.
    """
    limit = entry_limit_bytes() if max_bytes is None else int(max_bytes)
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        return None
    except OSError as exc:              # ELOOP: a symbolic link; EACCES, ENXIO (a socket) ...
        return _refuse(path, "a link" if os.path.islink(path) else exc.strerror or type(exc).__name__)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            return _refuse(path, "not a regular file")
        if st.st_size > limit:
            return _refuse(path, f"{format_bytes(st.st_size)}, above the limit of {format_bytes(limit)}")
        chunks, left = [], limit + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as exc:
        return _refuse(path, exc.strerror or type(exc).__name__)
    finally:
        os.close(fd)
    data = b"".join(chunks)
    return _refuse(path, f"it grew above {format_bytes(limit)}") if len(data) > limit else data


def replaceable_entry(path):
    """Whether a new entry may be stored at ``path``: nothing there, or a regular file (replaced by
    the atomic rename). Anything else in its place (a link, a FIFO, a folder) is left alone, with a
    warning, and the result is not cached."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return True
    except OSError:
        return False
    if stat.S_ISREG(st.st_mode):
        return True
    _log.warning("afmscan: warning: %s is not a regular file; leaving it alone, this result is not cached",
                 path)
    return False


def _npz_bytes_ok(data, limit):
    """Whether the arrays of an ``.npz`` held in ``data`` decompress to at most ``limit`` bytes."""
    try:
        heads = npz_headers(io.BytesIO(data))
    except InputError:
        return False
    return sum(float(np.prod(sh, dtype=np.float64)) * dt.itemsize for sh, dt in heads.values()) <= limit


def load_arrays(kind, key):
    """The arrays stored under ``(kind, key)``, or None (absent, refused, damaged, disabled)."""
    if not _enabled():
        return None
    path = _path(kind, key)
    data = read_entry(path)
    if data is None:
        return None
    if not _npz_bytes_ok(data, entry_limit_bytes()):
        return _refuse(path, "its arrays would decompress above the limit or are not plain arrays")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: np.array(z[k]) for k in z.files if k != "_digest"}
            digest = str(z["_digest"]) if "_digest" in z.files else None
    except Exception:                  # missing, truncated, not a zip (BadZipFile), a foreign entry
        return None
    return arrays if digest == _digest(arrays) else None


def store_arrays(kind, key, arrays):
    """Store ``arrays`` (a dict of numpy arrays) under ``(kind, key)``; errors are ignored."""
    if not _enabled():
        return
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    try:
        os.makedirs(os.path.join(cache_dir(), kind), exist_ok=True)
        if not replaceable_entry(_path(kind, key)):
            return
        with atomic_open(_path(kind, key), "wb", overwrite=True) as fh:
            np.savez(fh, _digest=np.array(_digest(arrays)), **arrays)
    except OSError:
        pass
