"""Every other format Gwyddion reads (about 170: JPK ``.jpk``, WSxM ``.stp/.top``, Bruker
``.spm``, Igor ``.ibw``, ``.asd``, ...), through gwyddionpy and Gwyddion's own converter.

gwyddionpy (Apache-2.0) finds and runs ``gwyconvert`` from gwyddionpy-converter (Gwyddion
itself, GPL-2, a separate program), which turns the file into a ``.gwy``; afmscan then reads
that ``.gwy`` with its own bounded reader (:mod:`afmscan.io.gwy_container`), so the channels,
their physical sizes and units are exactly what Gwyddion reads. Both packages come with the
``formats`` extra: ``pip install 'afmscan[formats]'``.

The converter is run here rather than through ``gwyddionpy.load`` so that it runs inside the
budget (:mod:`afmscan._shared.budget`): at most :data:`CONVERTER_TIMEOUT_S` seconds (or the
time budget, if smaller), with its address space limited to the memory budget plus
:data:`CONVERTER_BASE_BYTES` where the system allows it, and its ``.gwy`` output checked
before it is decoded. If gwyddionpy's converter helpers move, ``gwyddionpy.load`` is used
instead (without the memory limit).
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
from pathlib import Path

from .._shared.budget import ResourceLimitError, max_memory_bytes, max_seconds
from .._shared.errors import InputError
from .gwy_container import read_gwy_container
from .read_gwy import read_gwy
from .specimen import SUPPORTED_EXTENSIONS
from dataclasses import replace

__all__ = ["gwyddion_available", "convert_to_gwy", "read_gwyddion", "INSTALL_HINT", "CONVERTER_TIMEOUT_S"]

#: What to install for formats afmscan does not read natively.
INSTALL_HINT = "pip install 'afmscan[formats]' (gwyddionpy and Gwyddion's converter)"
#: Longest a conversion may run (seconds), whatever the time budget.
CONVERTER_TIMEOUT_S = 300.0
#: Address space the converter needs for itself (its libraries), on top of the memory budget.
CONVERTER_BASE_BYTES = 2 << 30


def gwyddion_available():
    """Whether gwyddionpy and its converter are installed."""
    try:
        from gwyddionpy._run import find_converter  # optional: the formats extra
    except ImportError:
        return False
    try:
        find_converter()
    except Exception:
        return False
    return True


def _limit_memory():          # runs in the child, before exec (POSIX only)
    import resource  # POSIX only

    limit = max_memory_bytes() + CONVERTER_BASE_BYTES
    try:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    except (ValueError, OSError):
        pass


def _first_line(text):
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    return lines[0] if lines else ""


def convert_to_gwy(path, out_gwy):
    """Convert ``path`` to a ``.gwy`` file with Gwyddion's converter; returns the Gwyddion module name.

    Raises
    ------
    InputError
        gwyddionpy is not installed (the message says what to install), or Gwyddion cannot
        read the file (its reason, in one line).
    ResourceLimitError
        The converter ran out of time or memory, or wrote more than the memory budget.
    """
    p = Path(path)
    try:
        import gwyddionpy  # optional: the formats extra
    except ImportError:
        raise InputError(f"{p.name}: afmscan reads {p.suffix or 'this format'} through Gwyddion; install "
                         f"it with {INSTALL_HINT}") from None
    timeout = min(CONVERTER_TIMEOUT_S, max_seconds())
    try:
        from gwyddionpy._run import converter_environment, find_converter  # optional: the formats extra
    except ImportError:       # a gwyddionpy whose internals moved: its public API, no memory limit
        try:
            data = gwyddionpy.load(p, timeout=timeout)
            data.to_gwy(out_gwy)
        except gwyddionpy.GwyddionPyError as exc:
            raise InputError(f"{p.name}: Gwyddion cannot read it ({_first_line(exc)})") from None
        return data.source_format
    try:
        binary = find_converter()
    except gwyddionpy.ConverterNotFoundError:
        raise InputError(f"{p.name}: Gwyddion's converter is not installed; {INSTALL_HINT}") from None
    try:
        proc = subprocess.run([binary, str(p), str(out_gwy)], capture_output=True, text=True, timeout=timeout,
                              env=converter_environment(), check=False,
                              preexec_fn=_limit_memory if os.name == "posix" else None)
    except subprocess.TimeoutExpired:
        raise ResourceLimitError(f"{p.name}: Gwyddion's converter did not finish within {timeout:g} s (the "
                                 f"time budget for reading a file); it was stopped") from None
    if proc.returncode != 0:
        msg = _first_line(proc.stderr) or f"exit status {proc.returncode}"
        if proc.returncode < 0 or "memory" in msg.lower():
            raise ResourceLimitError(f"{p.name}: Gwyddion's converter stopped ({msg}); reading it needs more "
                                     f"than the memory budget (afmscan --max-memory)")
        msg = msg.replace(f"'{p}'", p.name).replace(str(p), p.name)
        if "no module can load" in msg.lower():
            raise InputError(f"{p.name}: neither afmscan's readers ({', '.join(SUPPORTED_EXTENSIONS)}) nor "
                             f"Gwyddion's ({msg.split(': ')[-1].rstrip('.')}) read this file; check its format")
        raise InputError(f"{p.name}: Gwyddion cannot read it ({msg})")
    size = Path(out_gwy).stat().st_size
    if size > max_memory_bytes() // 2:
        raise ResourceLimitError(f"{p.name}: Gwyddion converted it to {size / 2**20:.0f} MiB of data, above half "
                                 f"the memory budget (afmscan --max-memory)")
    try:
        return json.loads(proc.stdout).get("module") or None
    except (json.JSONDecodeError, AttributeError):
        return None


def read_gwyddion(path, size_m=None, channel=None):
    """Read one channel of any file Gwyddion reads, as a :class:`~afmscan.io.specimen.Specimen`.

    The channel is chosen as for ``.gwy`` (:func:`afmscan.io.read_gwy.read_gwy`): by title, or the
    first height channel (a length unit, titled Topography/Height/Z first).
    """
    p = Path(path)
    with tempfile.TemporaryDirectory(prefix="afmscan-gwyconvert-") as tmp:
        out = os.path.join(tmp, "converted.gwy")
        module = convert_to_gwy(p, out)
        spec = read_gwy(out, size_m=size_m, channel=channel, name=p.name)
    meta = dict(spec.metadata)
    meta.update({"format": f"gwyddion:{module or 'unknown'}", "read_by": "Gwyddion's converter (gwyddionpy)"})
    return replace(spec, source=str(p), metadata=meta)


def gwyddion_container(path):
    """The converted file's ``GwyContainer`` and the Gwyddion module that read it (for ``afmscan info``)."""
    p = Path(path)
    with tempfile.TemporaryDirectory(prefix="afmscan-gwyconvert-") as tmp:
        out = os.path.join(tmp, "converted.gwy")
        module = convert_to_gwy(p, out)
        return read_gwy_container(out, name=p.name), module
