"""``read_specimen``: a height-map file to a :class:`~afmscan.io.specimen.Specimen`, by its extension.

One reader per native format (:data:`READERS`: ``read_image`` for PNG/TIFF/NPY, ``read_gwy`` for
``.gwy``/``.gsf``, ``read_mi``, ``read_nid``); every other extension goes to ``read_gwyddion``
(gwyddionpy and Gwyddion's converter, the ``formats`` extra). The data model and the checks the
readers share are in :mod:`afmscan.io.specimen`, below all of them.
"""

from __future__ import annotations

from pathlib import Path

from .._shared.errors import InputError
from .read_gwy import read_gsf, read_gwy
from . import read_gwyddion as _gwyddion
from .read_image import read_npy, read_png, read_tiff
from .read_mi import read_mi
from .read_nid import read_nid
from .specimen import SUPPORTED_EXTENSIONS, UNITLESS_Z, _positive, physical_size

__all__ = ["READERS", "read_specimen", "check_regular_file"]

#: extension -> its reader
READERS = {
    ".png": read_png,
    ".tif": read_tiff,
    ".tiff": read_tiff,
    ".npy": read_npy,
    ".gwy": read_gwy,
    ".gsf": read_gsf,
    ".mi": read_mi,
    ".nid": read_nid,
}


def check_regular_file(p, what="specimen file"):
    """One line if ``p`` (a :class:`~pathlib.Path`) is missing, a folder, or not a regular file.

    Examples
    --------
    >>> check_regular_file(Path("/"))
    Traceback (most recent call last):
    ...
    afmscan._shared.errors.InputError: / is a directory, not a specimen file
    """
    if not p.exists():
        raise InputError(f"{p}: no such file")
    if p.is_dir():
        raise InputError(f"{p} is a directory, not a {what}")
    if not p.is_file():
        raise InputError(f"{p} is not a regular file (a device, pipe or socket); give a height-map file")


def read_specimen(path, size_m=None, z_range_m=None, channel=None):
    """Read a height map from a file, dispatching on its extension.

    Parameters
    ----------
    path : str or Path
        ``.png``, ``.tif``/``.tiff``, ``.npy``, ``.gwy``, ``.gsf``, ``.mi`` or ``.nid`` (native
        readers), or any other format Gwyddion reads (``.jpk``, ``.stp``, ``.spm``, ``.ibw``...)
        through gwyddionpy when the ``formats`` extra is installed
        (:mod:`afmscan.io.read_gwyddion`).
    size_m : float or (float, float), optional
        Physical width (height from the aspect ratio: square pixels) or ``(width, height)`` in
        metres, for files that carry no physical size (PNG/TIFF/NPY; default
        ``DEFAULT_WIDTH_M`` = 5 um wide). A file's own size (``.gwy``, ``.gsf``, ``.mi``,
        ``.nid``, a PNG with ``Gwy::XReal``) always wins; ``size_m`` is then ignored and noted
        in ``metadata["size_m_ignored"]``. Use :func:`specimen_from_array` to re-scale.
    z_range_m : float, optional
        PNG/TIFF only: the height that the full scale of the bit depth stands for
        (default ``DEFAULT_Z_RANGE_M`` = 100 nm), unless a PNG carries ``Gwy::ZMin``/
        ``Gwy::ZMax``. Refused (ValueError) for formats with height units.
    channel : str, optional
        Channel to read: ``.gwy`` data field title, ``.mi`` buffer label, ``.nid`` channel
        (``"Topography"`` or ``"Scan backward/Topography"``), PNG/TIFF colour
        (``"luminance"``, ``"red"``, ``"green"``, ``"blue"``), the channel title Gwyddion gives
        for other formats (``afmscan info FILE`` lists them). Default: the height channel.

    Returns
    -------
    Specimen

    Raises
    ------
    ValueError
        Missing file, unsupported extension, corrupt or truncated file, unknown channel,
        non-finite or constant heights, or an image outside the size limits.
    """
    p = Path(path)
    ext = p.suffix.lower()
    check_regular_file(p)
    native = ext in READERS
    if not native:
        if not _gwyddion.gwyddion_available():
            raise InputError(f"{p.name}: afmscan reads {', '.join(SUPPORTED_EXTENSIONS)} natively; for "
                             f"{ext or 'a file without extension'} (and the other formats Gwyddion reads) install "
                             f"the formats extra: pip install 'afmscan[formats]'")
    if z_range_m is not None:
        if ext not in UNITLESS_Z:
            raise InputError(f"{p.name}: z_range_m applies only to PNG/TIFF images (which carry no "
                             f"height unit); {ext} files give heights in physical units")
        z_range_m = _positive(z_range_m, "z_range_m")
    if size_m is not None:
        physical_size(size_m, (1, 1))  # validates the value early
    if p.stat().st_size == 0:
        raise InputError(f"{p.name}: file is empty")
    reader = READERS[ext] if native else _gwyddion.read_gwyddion
    kwargs = {"size_m": size_m, "channel": channel}
    if ext in UNITLESS_Z:
        kwargs["z_range_m"] = z_range_m
    return reader(p, **kwargs)
