"""A bounded, linear-time reader of Gwyddion's ``GWYP`` serialisation into gwyfile's objects.

Why our own deserialiser: gwyfile 0.3's ``load`` (which gwyddionpy also uses) copies the rest
of the buffer at every component, so a 4 MB file of small components takes minutes
(quadratic), and it trusts the item counts of string and object arrays, so a 33-byte file
can ask for 5 GB. This one walks the bytes once, checks every declared size against the
bytes that are really there before it allocates anything, bounds the nesting depth and the
number of components (through :func:`afmscan._shared.budget.check_budget`), and returns
the same objects (``gwyfile.objects.GwyContainer``, ``GwyDataField``, ``GwySIUnit``...), so
everything downstream, and writing, stays with gwyfile. Numeric arrays are read-only
``numpy.frombuffer`` views (no copy).

Format (Gwyddion user guide, "Gwyddion native file format"): the magic ``GWYP``, then one
object: its type name (NUL-terminated), a little-endian uint32 byte count and that many
bytes of components. A component is a NUL-terminated name, a one-character type code and
the value: ``b`` bool (1 byte), ``c`` char, ``i`` int32, ``q`` int64, ``d`` float64, ``s``
NUL-terminated string, ``o`` object; arrays ``C I Q D S O`` are a uint32 count and the items.
"""

from __future__ import annotations

import struct
from collections import OrderedDict
from pathlib import Path

import numpy as np

from .._shared.budget import Deadline, check_budget
from .._shared.errors import InputError
from .._shared.budget import max_memory_bytes
from .specimen import check_file_size
from gwyfile.objects import _gwyddion_types, GwyObject

__all__ = ["read_gwy_container", "parse_gwy_bytes", "MAX_DEPTH", "BYTES_PER_COMPONENT"]

#: Deepest nesting of objects accepted (real files nest 3-4 levels).
MAX_DEPTH = 64
#: Memory a decoded component costs in Python (its name, value object and dict slot), for the
#: budget: a file may hold at most budget / this many components.
BYTES_PER_COMPONENT = 400
_ARRAY_TYPES = {"C": np.dtype("u1"), "I": np.dtype("<i4"), "Q": np.dtype("<i8"), "D": np.dtype("<f8")}
_SCALARS = {"i": ("<i", 4), "q": ("<q", 8), "d": ("<d", 8)}
_MAX_NAME = 4096


class _Walk:
    def __init__(self, data, name):
        self.data = data
        self.name = name
        self.n_items = 0
        self.max_items = None
        self.deadline = Deadline(f"reading {name}")

    def bad(self, why, pos):
        return InputError(f"{self.name}: corrupt or truncated .gwy file ({why} at byte {pos})")

    def cstring(self, pos, end, what):
        nul = self.data.find(b"\0", pos, min(end, pos + _MAX_NAME))
        if nul < 0:
            raise self.bad(f"unterminated {what}", pos)
        try:
            return self.data[pos:nul].decode("utf-8"), nul + 1
        except UnicodeDecodeError:
            raise self.bad(f"{what} is not UTF-8", pos) from None

    def count(self, n=1):
        self.n_items += n
        self.deadline.check()
        if self.n_items > self.max_items:
            check_budget(self.n_items * BYTES_PER_COMPONENT, 0,
                         f"{self.name} ({self.n_items} or more components)")

    def uint32(self, pos, end):
        if pos + 4 > end:
            raise self.bad("item count cut off", pos)
        return struct.unpack_from("<I", self.data, pos)[0], pos + 4

    def obj(self, pos, end, depth):
        """One serialised object starting at ``pos`` inside ``[pos, end)`` -> (object, next pos)."""
        if depth > MAX_DEPTH:
            raise self.bad(f"objects nested deeper than {MAX_DEPTH}", pos)
        type_name, p = self.cstring(pos, end, "object type name")
        size, p = self.uint32(p, end)
        stop = p + size
        if stop > end:
            raise self.bad(f"object {type_name!r} claims {size} bytes, {end - p} are left", pos)
        comps, codes = {}, {}
        d, find, decode_value = self.data, self.data.find, self.value
        n = 0
        while p < stop:                      # the hot loop: one component per turn, inlined for speed
            nul = find(b"\0", p, min(stop, p + _MAX_NAME))
            if nul < 0:
                raise self.bad("unterminated component name", p)
            try:
                cname = d[p:nul].decode("utf-8")
            except UnicodeDecodeError:
                raise self.bad("component name is not UTF-8", p) from None
            p = nul + 1
            if p >= stop:
                raise self.bad(f"component {cname!r} has no type", p)
            code = chr(d[p])
            comps[cname], p = decode_value(code, p + 1, stop, depth, cname)
            codes[cname] = code
            n += 1
            if n & 0xFFFF == 0:
                self.count(0x10000)
        self.count(n & 0xFFFF)
        comps = comps if type_name == "GwyContainer" else OrderedDict(comps)   # gwyfile wants one
        cls = _gwyddion_types.get(type_name)
        try:
            if cls is None:
                return GwyObject(type_name, comps, typecodes=codes), stop
            return cls(data=comps, typecodes=codes), stop
        except Exception as exc:   # gwyfile's constructors assert on their own fields
            raise self.bad(f"object {type_name!r} is malformed ({type(exc).__name__})", pos) from None

    def value(self, code, p, stop, depth, cname):
        d = self.data
        if code == "b" or code == "c":
            if p + 1 > stop:
                raise self.bad(f"component {cname!r} cut off", p)
            return (d[p] != 0 if code == "b" else d[p]), p + 1
        if code in _SCALARS:
            fmt, n = _SCALARS[code]
            if p + n > stop:
                raise self.bad(f"component {cname!r} cut off", p)
            return struct.unpack_from(fmt, d, p)[0], p + n
        if code == "s":
            nul = d.find(b"\0", p, stop)
            if nul < 0:
                raise self.bad(f"string {cname!r} unterminated", p)
            return d[p:nul].decode("utf-8", errors="replace"), nul + 1
        if code == "o":
            return self.obj(p, stop, depth + 1)
        if code in _ARRAY_TYPES:
            n, p = self.uint32(p, stop)
            dt = _ARRAY_TYPES[code]
            if n * dt.itemsize > stop - p:
                raise self.bad(f"array {cname!r} claims {n} items of {dt.itemsize} bytes, {stop - p} bytes "
                               f"are left", p)
            arr = np.frombuffer(d, dtype=dt, count=n, offset=p)
            return (arr.tobytes() if code == "C" else arr), p + n * dt.itemsize
        if code == "S":
            n, p = self.uint32(p, stop)
            if n > stop - p:           # every string has at least its NUL
                raise self.bad(f"string array {cname!r} claims {n} strings in {stop - p} bytes", p)
            self.count(n)
            out = []
            for _ in range(n):
                nul = d.find(b"\0", p, stop)
                if nul < 0:
                    raise self.bad(f"string array {cname!r} cut off", p)
                out.append(d[p:nul].decode("utf-8", errors="replace"))
                p = nul + 1
            return out, p
        if code == "O":
            n, p = self.uint32(p, stop)
            if 6 * n > stop - p:       # every object has at least a 1-byte name, NUL and size
                raise self.bad(f"object array {cname!r} claims {n} objects in {stop - p} bytes", p)
            out = []
            for _ in range(n):
                o, p = self.obj(p, stop, depth + 1)
                out.append(o)
            return out, p
        raise self.bad(f"unknown type code {code!r} of component {cname!r}", p - 1)


def parse_gwy_bytes(data, name="data"):
    """Decode the bytes of a ``.gwy`` file (with its ``GWYP`` magic) into gwyfile objects.

    Raises
    ------
    InputError
        For anything that is not a well-formed serialisation (one line, with the byte offset).
    ResourceLimitError
        For more components than the memory budget allows.
    """
    if data[:4] != b"GWYP":
        raise InputError(f"{name}: not a Gwyddion .gwy file (no GWYP magic); expected a file saved by "
                         f"Gwyddion or gwyfile")
    w = _Walk(data, name)
    w.max_items = max_memory_bytes() // BYTES_PER_COMPONENT
    obj, end = w.obj(4, len(data), 0)
    if end != len(data):
        raise w.bad(f"{len(data) - end} bytes after the top-level object", end)
    return obj


def read_gwy_container(path, name=None):
    """Read a ``.gwy`` file into a ``gwyfile.objects.GwyContainer`` (see :func:`parse_gwy_bytes`).

    ``name`` names the file in messages (default: its file name).
    """
    p = Path(path)
    check_file_size(p)
    return parse_gwy_bytes(p.read_bytes(), name or p.name)
