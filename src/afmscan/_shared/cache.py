"""A small on-disk cache of arrays for results that are slow to compute and never change for
the same inputs (the inverse-optimal weights of a stage axis: two SDPs, ~1 s).

Entries are ``.npz`` files (no pickles) in ``$AFMSCAN_CACHE_DIR``, else
``$XDG_CACHE_HOME/afmscan``, else ``~/.cache/afmscan``, one sub-folder per kind, named by a
SHA-256 key of everything the result depends on (the caller includes its code's version). An
entry also holds the digest of its own arrays: a damaged or foreign file is ignored and
recomputed, never trusted. Writing is best effort through the atomic writer (a read-only home
folder just means no cache). ``AFMSCAN_NO_CACHE=1`` turns it off.
"""

from __future__ import annotations

import hashlib
import os

import numpy as np

from .fileio import atomic_open

__all__ = ["cache_dir", "cache_key", "load_arrays", "store_arrays", "source_digest"]


def cache_dir():
    """The afmscan cache folder (see the module docstring); not created here."""
    if os.environ.get("AFMSCAN_CACHE_DIR"):
        return os.environ["AFMSCAN_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "afmscan")


def _enabled():
    return os.environ.get("AFMSCAN_NO_CACHE", "").strip() not in ("1", "true", "yes")


def cache_key(*parts):
    """SHA-256 hex of the parts: arrays by dtype, shape and bytes; anything else by ``repr``."""
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            a = np.ascontiguousarray(p)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(p).encode())
        h.update(b"\x00")
    return h.hexdigest()


def source_digest(*paths):
    """SHA-256 of source files (a cache key part that changes when the code does)."""
    h = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()[:16]


def _digest(arrays):
    return cache_key(*[x for k in sorted(arrays) for x in (k, np.asarray(arrays[k]))])


def _path(kind, key):
    return os.path.join(cache_dir(), kind, f"{key}.npz")


def load_arrays(kind, key):
    """The arrays stored under ``(kind, key)``, or None (absent, damaged, disabled)."""
    if not _enabled():
        return None
    try:
        with np.load(_path(kind, key), allow_pickle=False) as z:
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
        with atomic_open(_path(kind, key), "wb", overwrite=True) as fh:
            np.savez(fh, _digest=np.array(_digest(arrays)), **arrays)
    except OSError:
        pass
