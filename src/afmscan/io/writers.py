"""Atomic writers for height maps: ``.npy``, ``.png``, Gwyddion ``.gwy`` and ``.gsf``.

Every writer goes through :func:`afmscan._shared.fileio.atomic_open` (a unique temporary
file in the target folder, then one rename), so a reader never sees a half-written file and
an interrupted run leaves nothing behind. Existing files are kept unless ``overwrite=True``.
Heights and lateral sizes are in metres.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._shared.errors import InputError
from .._shared.fileio import atomic_open
from .png_render import render_height_map
from gwyfile.objects import GwyContainer, GwyDataField
import io
import json
import tifffile

__all__ = ["write_npy", "write_png", "write_gwy", "write_gsf", "write_tiff", "write_image", "WRITERS"]


def _atomic(path, write, overwrite):
    """Call ``write(binary_file)`` on a temporary file, then publish it as ``path``."""
    with atomic_open(path, "wb", overwrite=overwrite) as f:
        write(f)
    return Path(path)


def _height_map(z):
    z = np.asarray(z)
    if z.ndim != 2 or min(z.shape) < 1:
        raise InputError(f"a height map must be a 2-D array, got shape {z.shape}")
    if not np.issubdtype(z.dtype, np.number):
        raise InputError(f"a height map must be numeric, got dtype {z.dtype}")
    return z


def _lateral(xreal_m, yreal_m):
    try:
        x, y = float(xreal_m), float(yreal_m)
    except (TypeError, ValueError):
        raise InputError(f"lateral sizes must be numbers in metres, got {xreal_m!r}, {yreal_m!r}") from None
    if not (x > 0 and y > 0 and math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"lateral sizes must be positive and finite (metres), got {x!r}, {y!r}")
    return x, y


def write_npy(path, z, *, overwrite=False):
    """Write a height map (metres) as a NumPy ``.npy`` file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
    z : array_like, shape (rows, cols)
        Heights in metres (dtype kept).
    overwrite : bool
        Replace an existing file (default False: raise ``FileExistsError``).

    Returns
    -------
    pathlib.Path
    """
    z = _height_map(z)
    return _atomic(path, lambda f: np.save(f, z, allow_pickle=False), overwrite)


def _nice_length(span_m):
    """A 1-2-5 length near a fifth of ``span_m``, and its label."""
    target = span_m / 5.0
    e = math.floor(math.log10(target))
    best = min((m * 10 ** e for m in (1, 2, 5, 10)), key=lambda v: abs(math.log(v / target)))
    for unit, scale in (("mm", 1e-3), ("µm", 1e-6), ("nm", 1e-9), ("pm", 1e-12)):
        if best >= scale * 0.999:
            return best, f"{best / scale:g} {unit}"
    return best, f"{best:g} m"


def write_png(path, z, pixel_size_m=None, title=None, *, cmap="afmhot", zlabel="height (nm)", zero_based=False,
              overwrite=False):
    """Render a height map to a PNG: colour map, colour bar in nm, scale bar.

    Parameters
    ----------
    path : str or os.PathLike
    z : array_like, shape (rows, cols)
        Heights in metres (NaN shown blank).
    pixel_size_m : float or (float, float), optional
        Pixel size in metres, ``(dy, dx)`` for non-square pixels. When given, a scale bar
        is drawn and the pixel aspect respected; otherwise the axes are in pixels.
    title : str, optional
    cmap : str
        Colour map (default ``"afmhot"``, Gwyddion-like; ``"gray"``; other names from
        matplotlib). Drawn with Pillow (:mod:`afmscan.io.png_render`), no matplotlib figure.
    zlabel : str
        The colour bar's label (default ``"height (nm)"``; the values are drawn in nm).
    zero_based : bool
        Colour scale from 0 (a standard deviation) instead of from the minimum.
    overwrite : bool
        Replace an existing file (default False: raise ``FileExistsError``).

    Returns
    -------
    pathlib.Path
    """
    z = np.asarray(_height_map(z), dtype=np.float64)
    if pixel_size_m is not None:
        dy, dx = (pixel_size_m, pixel_size_m) if np.ndim(pixel_size_m) == 0 else pixel_size_m
        pixel_size_m = _lateral(dy, dx)
    img = render_height_map(z, pixel_size_m, title, cmap, zlabel, zero_based)
    return _atomic(path, lambda f: img.save(f, format="PNG", compress_level=3), overwrite)


def write_gwy(path, z, xreal_m, yreal_m, title="Height", *, channels=(), overwrite=False):
    """Write a height map as a Gwyddion native ``.gwy`` file (gwyfile), atomically.

    Parameters
    ----------
    path : str or os.PathLike
    z : array_like, shape (rows, cols)
        Heights in metres (stored as float64, z unit ``m``).
    xreal_m, yreal_m : float
        Physical width and height of the whole image in metres (lateral unit ``m``).
    title : str
        Channel title (default ``"Height"``).
    channels : sequence of (str, array_like) or (str, array_like, str)
        Further channels ``(title, values in metres)`` of the same shape and size, stored as
        channels 1, 2, ... (e.g. ``("Uncertainty (1 sigma)", std_m)``); a third item is the
        channel's value unit instead of ``m`` (``""``: unitless, e.g. a 0/1 mask).
    overwrite : bool
        Replace an existing file (default False: raise ``FileExistsError``).

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> import numpy as np, os, tempfile
    >>> from afmscan.io.read_gwy import read_gwy
    >>> p = os.path.join(tempfile.mkdtemp(), "two.gwy")
    >>> sd = np.arange(16.0).reshape(4, 4) * 1e-10
    >>> _ = write_gwy(p, np.zeros((4, 4)), 1e-6, 1e-6, channels=[("Uncertainty (1 sigma)", sd)])
    >>> bool(np.allclose(read_gwy(p, channel="Uncertainty (1 sigma)").z_m, sd))
    True
    """
    z = np.ascontiguousarray(_height_map(z), dtype=np.float64)
    x, y = _lateral(xreal_m, yreal_m)
    c = GwyContainer()
    c["/0/data"] = GwyDataField(z, xreal=x, yreal=y, si_unit_xy="m", si_unit_z="m")
    c["/0/data/title"] = str(title or "Height")
    for k, (name, extra, *unit) in enumerate(channels, start=1):
        extra = np.ascontiguousarray(_height_map(extra), dtype=np.float64)
        if extra.shape != z.shape:
            raise InputError(f"channel {name!r} has shape {extra.shape}, the height map {z.shape}")
        c[f"/{k}/data"] = GwyDataField(extra, xreal=x, yreal=y, si_unit_xy="m", si_unit_z=unit[0] if unit else "m")
        c[f"/{k}/data/title"] = str(name)
    return _atomic(path, c.tofile, overwrite)


def write_gsf(path, z, xreal_m, yreal_m, title=None, *, overwrite=False):
    """Write a height map as a Gwyddion Simple Field ``.gsf`` file, atomically.

    The format: an ASCII header (``Gwyddion Simple Field 1.0``, then ``XRes``, ``YRes``,
    ``XReal``, ``YReal``, ``XYUnits``, ``ZUnits`` and optionally ``Title``, one
    ``Key = value`` per line), 1-4 NUL bytes padding it to a multiple of 4 bytes, then
    the heights as little-endian float32, row by row from the top.

    Parameters
    ----------
    path : str or os.PathLike
    z : array_like, shape (rows, cols)
        Heights in metres.
    xreal_m, yreal_m : float
        Physical width and height of the whole image in metres.
    title : str, optional
    overwrite : bool
        Replace an existing file (default False: raise ``FileExistsError``).

    Returns
    -------
    pathlib.Path

    References
    ----------
    .. [1] Gwyddion user guide, "Gwyddion Simple Field (.gsf)" file format.
    """
    z = _height_map(z)
    x, y = _lateral(xreal_m, yreal_m)
    h, w = z.shape
    lines = ["Gwyddion Simple Field 1.0", f"XRes = {w}", f"YRes = {h}", f"XReal = {x!r}",
             f"YReal = {y!r}", "XYUnits = m", "ZUnits = m"]
    if title:
        lines.append(f"Title = {' '.join(str(title).split())}")
    head = ("\n".join(lines) + "\n").encode("utf-8")
    pad = 4 - len(head) % 4
    data = np.ascontiguousarray(z, dtype="<f4").tobytes()

    def _write(f):
        f.write(head + b"\0" * pad + data)

    return _atomic(path, _write, overwrite)


def write_tiff(path, z, xreal_m, yreal_m, title=None, *, overwrite=False):
    """Write a height map as a float32 TIFF in metres (tifffile), atomically.

    The ImageDescription holds ``{"afmscan_height_map": 1, "z_unit": "m", "x_size_m": ...,
    "y_size_m": ..., "channel": ...}`` (JSON), from which :func:`afmscan.io.read_specimen`
    takes the heights and size back unchanged; other programs (ImageJ, Fiji, Python) see a
    plain 32-bit float image of heights in metres. The resolution tags give the pixels per
    centimetre.

    Parameters
    ----------
    path : str or os.PathLike
    z : array_like, shape (rows, cols)
        Heights in metres.
    xreal_m, yreal_m : float
        Physical width and height of the whole image in metres.
    title : str, optional
    overwrite : bool
    """
    z = np.ascontiguousarray(_height_map(z), dtype="<f4")
    x, y = _lateral(xreal_m, yreal_m)
    h, w = z.shape
    desc = json.dumps({"afmscan_height_map": 1, "z_unit": "m", "x_size_m": x, "y_size_m": y,
                       "channel": str(title or "height")})

    def _write(f):
        buf = io.BytesIO()      # tifffile wants a named file or a buffer, not a bare descriptor
        tifffile.imwrite(buf, z, description=desc, metadata=None, resolution=(w / (x * 100), h / (y * 100)),
                         resolutionunit="CENTIMETER")
        f.write(buf.getvalue())

    return _atomic(path, _write, overwrite)


#: extension -> writer, for :func:`write_image`
WRITERS = {".npy": "npy", ".png": "png", ".gwy": "gwy", ".gsf": "gsf", ".tif": "tif", ".tiff": "tif"}


def write_image(path, z, *, pixel_size_m=None, title=None, overwrite=False):
    """Write a height map in the format named by the file extension.

    Parameters
    ----------
    path : str or os.PathLike
        Ending in ``.npy``, ``.png``, ``.gwy`` or ``.gsf``.
    z : array_like, shape (rows, cols)
        Heights in metres.
    pixel_size_m : float or (float, float), optional
        Pixel size ``(dy, dx)`` in metres; needed for ``.gwy`` and ``.gsf``.
    title : str, optional
    overwrite : bool

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        For an unknown extension, or ``.gwy``/``.gsf`` without a pixel size.
    """
    ext = Path(path).suffix.lower()
    kind = WRITERS.get(ext)
    if kind is None:
        raise InputError(f"cannot write {path}: use a .npy, .png, .gwy, .gsf or .tif file name")
    if kind == "npy":
        return write_npy(path, z, overwrite=overwrite)
    if kind == "png":
        return write_png(path, z, pixel_size_m, title, overwrite=overwrite)
    if pixel_size_m is None:
        raise InputError(f"{ext} files store the physical size: give the pixel size")
    # .tif as written here stores it too
    dy, dx = (pixel_size_m, pixel_size_m) if np.ndim(pixel_size_m) == 0 else pixel_size_m
    h, w = np.shape(z)[:2]
    if kind == "gwy":
        return write_gwy(path, z, w * float(dx), h * float(dy), title or "Height",
                         overwrite=overwrite)
    if kind == "tif":
        return write_tiff(path, z, w * float(dx), h * float(dy), title, overwrite=overwrite)
    return write_gsf(path, z, w * float(dx), h * float(dy), title, overwrite=overwrite)
