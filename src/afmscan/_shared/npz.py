"""Sizes of the arrays in an ``.npz`` from their headers, before anything is decompressed.

A small zipped ``.npz`` can inflate to gigabytes (a 3.5 MB file holding a 3.5 GB boolean
mask); :func:`npz_headers` reads only each member's ``.npy`` header, and
:func:`check_npz_budget` refuses a file whose arrays would not fit the memory budget.
"""

from __future__ import annotations

import zipfile

import numpy as np

from .budget import check_budget
from .errors import InputError

__all__ = ["npz_headers", "check_npz_budget"]


def npz_headers(path):
    """``{name: (shape, dtype)}`` of the arrays of an ``.npz`` (no data read).

    Raises
    ------
    InputError
        Not a zip file, or a member that is not an ``.npy`` array, or one holding objects.
    """
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, NotImplementedError) as exc:   # e.g. "zip file version 9.9"
        raise InputError(f"{path}: not a readable .npz file ({type(exc).__name__})") from None
    out = {}
    with zf:
        for member in zf.namelist():
            if not member.endswith(".npy"):
                continue
            try:
                with zf.open(member) as fh:
                    version = np.lib.format.read_magic(fh)
                    reader = np.lib.format.read_array_header_1_0 if version == (1, 0) else \
                        np.lib.format.read_array_header_2_0
                    shape, _fortran, dtype = reader(fh)
            except Exception as exc:
                raise InputError(f"{path}: array {member[:-4]!r} is not a valid .npy member "
                                 f"({type(exc).__name__})") from None
            if dtype.hasobject:
                raise InputError(f"{path}: array {member[:-4]!r} holds Python objects; save plain arrays")
            out[member[:-4]] = (tuple(int(s) for s in shape), dtype)
    return out


def check_npz_budget(path, factor=2.0):
    """The headers of :func:`npz_headers`, after checking that ``factor`` times the arrays' bytes
    (the decoded arrays and a working copy) fit the memory budget."""
    heads = npz_headers(path)
    total = sum(float(np.prod(s, dtype=np.float64)) * d.itemsize for s, d in heads.values())
    check_budget(total * factor, 0, f"{path} ({total / 2**20:.0f} MiB of arrays once decompressed)")
    return heads
