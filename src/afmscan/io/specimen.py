"""The :class:`Specimen` (a height map in metres with its physical size), its checks and ``save_specimen``.

A specimen is what the simulated microscope images: a 2-D float64 height map ``z_m`` in
metres, row 0 at the top of the image and column 0 at the left (the Gwyddion convention), over a
physical area of ``x_size_m`` (width) by ``y_size_m`` (height). Pixels may be non-square:
``pixel_size_m`` is ``(dy, dx) = (y_size_m / rows, x_size_m / columns)``.

``read_specimen`` (:mod:`afmscan.io.read`) dispatches on the file extension to one reader per format
(``read_image``: PNG/TIFF/NPY; ``read_gwy``: Gwyddion ``.gwy`` and ``.gsf``; ``read_mi``:
Agilent/Keysight PicoView ``.mi``; ``read_nid``: Nanosurf ``.nid``); every other extension goes
to ``read_gwyddion`` (gwyddionpy and Gwyddion's converter, the ``formats`` extra). Every reader refuses bad
input with a one-line ``ValueError`` naming the problem and what would be valid; the limits are
the module constants below. See ``docs/formats.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._shared.budget import check_budget
from .._shared.errors import InputError
from .._shared.validate import MAX_PIXELS, MIN_SIDE, check_shape
from ..units import parse_length
from . import writers
from .level import apply_levelling
from PIL import Image
from PIL.PngImagePlugin import PngInfo
import io

__all__ = [
    "Specimen", "specimen_from_array", "save_specimen", "SUPPORTED_EXTENSIONS",
    "MAX_PIXELS", "MIN_SIDE", "MAX_FILE_BYTES", "DEFAULT_WIDTH_M", "DEFAULT_Z_RANGE_M",
]

#: Largest accepted file on disk (1 GiB): checked before a file is read into memory.
MAX_FILE_BYTES = 1 << 30
#: Width assumed for PNG/TIFF/NPY files, which carry no physical size (height from the aspect
#: ratio, i.e. square pixels), unless ``size_m`` is given.
DEFAULT_WIDTH_M = 5e-6
#: Height range assumed for PNG/TIFF images (full scale of the bit depth), unless ``z_range_m``
#: is given or the PNG carries Gwyddion's ``Gwy::ZMin``/``Gwy::ZMax`` keys.
DEFAULT_Z_RANGE_M = 100e-9

#: the extensions afmscan reads natively (their readers: :mod:`afmscan.io.read`)
SUPPORTED_EXTENSIONS = (".png", ".tif", ".tiff", ".npy", ".gwy", ".gsf", ".mi", ".nid")
#: formats whose heights carry no unit, for which ``z_range_m`` applies
UNITLESS_Z = (".png", ".tif", ".tiff")


def _fmt_len(v):
    """Short human form of a length in metres (for messages)."""
    for unit, f in (("mm", 1e-3), ("um", 1e-6), ("nm", 1e-9), ("pm", 1e-12)):
        if abs(v) >= f:
            return f"{v / f:.4g} {unit}"
    return f"{v:.3g} m"


def check_file_size(path, limit=MAX_FILE_BYTES):
    """Refuse a file larger than ``limit`` bytes before reading it into memory."""
    size = Path(path).stat().st_size
    if size > limit:
        raise InputError(f"{Path(path).name}: file is {size / 2**20:.0f} MiB, above the limit of "
                         f"{limit / 2**20:.0f} MiB for this format")
    return size


#: Bytes per pixel of reading a height map: the raw values, their float64 copy, the Specimen's own
#: copy and a levelled one (4 x 8 bytes).
BYTES_PER_PIXEL = 32


def check_pixels_budget(rows, cols, what, per_pixel=BYTES_PER_PIXEL):
    """Refuse a ``rows x cols`` read (from a header, before any data) over the memory budget."""
    check_budget(float(rows) * float(cols) * per_pixel, 0, f"{what} ({rows} x {cols} px)")


def check_heights(z, what="image"):
    """Refuse non-finite, unphysical or constant heights (one line, with the count of bad pixels)."""
    finite = np.isfinite(z)
    if not finite.all():
        n_nan = int(np.isnan(z).sum())
        n_inf = int(z.size - finite.sum() - n_nan)
        raise InputError(f"{what} has {n_nan} NaN and {n_inf} infinite height values (of {z.size}); "
                         f"all heights must be finite numbers: fill or crop the missing data first")
    lo, hi = float(z.min()), float(z.max())
    if max(-lo, hi) > MAX_HEIGHT_M:
        n = int((np.abs(z) > MAX_HEIGHT_M).sum())
        raise InputError(f"{what} has {n} height values beyond any physical height (up to "
                         f"{max(-lo, hi):.3g} m; the limit is {MAX_HEIGHT_M:g} m): a corrupt file or a wrong unit")
    if hi - lo <= 1e-15 * max(1.0, abs(hi)) or hi == lo:
        raise InputError(f"{what} is constant (every height is {lo:.6g} m): a specimen needs some "
                         f"topography to image")


#: Largest lateral size accepted from a file's header (1 m): beyond it the header is corrupt.
MAX_FILE_SIZE_M = 1.0
#: Smallest pixel accepted from a file's header (1 pm, as the planner's): below it the header is
#: corrupt or in the wrong unit.
MIN_FILE_PIXEL_M = 1e-12
#: Largest pixel count read from a header before the shape check (which then names the limit).
_MAX_COUNT = 10 ** 15
#: Largest height (absolute, in metres) accepted: values beyond it are no physical height.
MAX_HEIGHT_M = 1.0


def header_number(value, where, key):
    """A header value as a finite float, or an :class:`InputError` naming the file and the key.

    ``where`` is the file (and field) for the message, ``key`` the header key (``"xreal"``).
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, str, np.integer, np.floating)):
        raise InputError(f"{where}: header {key} is {_short(value)}, not a number")
    try:
        v = float(value)
    except (ValueError, OverflowError):
        raise InputError(f"{where}: header {key} = {_short(value)} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{where}: header {key} = {_short(value)} is not a finite number")
    return v


def header_whole(value, where, key):
    """A header value as a non-negative whole number (a pixel count), else an :class:`InputError`."""
    v = header_number(value, where, key)
    if v != int(v) or not 0 <= v <= _MAX_COUNT:
        raise InputError(f"{where}: header {key} = {_short(value)} is not a whole number of pixels")
    return int(v)


def header_length(value, where, key, pixels=1, factor=1.0):
    """A lateral size from a header (times the unit's ``factor``), in metres: finite, positive, at most
    :data:`MAX_FILE_SIZE_M` and at least :data:`MIN_FILE_PIXEL_M` per pixel of ``pixels``."""
    v = header_number(value, where, key)
    m = v * factor
    if not (m > 0 and math.isfinite(m)):
        raise InputError(f"{where}: header {key} = {_short(value)} is not a positive length")
    if m > MAX_FILE_SIZE_M or m / max(1, pixels) < MIN_FILE_PIXEL_M:
        raise InputError(f"{where}: header {key} = {_short(value)} gives {m:.3g} m over {pixels} px, outside "
                         f"{MIN_FILE_PIXEL_M:g} m per pixel .. {MAX_FILE_SIZE_M:g} m: a corrupt header or a wrong unit")
    return m


def _short(value, n=40):
    """``repr`` of a header value cut to ``n`` characters (a type name for arrays and objects)."""
    if isinstance(value, np.ndarray) or isinstance(value, (list, tuple, dict)) or hasattr(value, "items"):
        return f"a {type(value).__name__}"
    r = repr(value)
    return r if len(r) <= n else r[:n] + "..."


def scaled_heights(raw, scale, offset, what, key):
    """``raw * scale + offset`` as float64 heights in metres, refusing values that overflow.

    ``key`` names the header values the scale comes from (for the message).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        raw = np.asarray(raw, dtype=np.float64)
        if not np.isfinite(raw).all():
            check_heights(raw, what)           # the file itself holds NaN or infinities
        z = raw * scale + offset
    if not np.isfinite(z).all():
        raise InputError(f"{what}: heights overflow when scaled by the header's {key}; a corrupt header")
    return z


def _positive(value, name):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a positive length in metres, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a positive finite length in metres, got {value!r}")
    return v


def physical_size(size_m, shape, default_width_m=DEFAULT_WIDTH_M):
    """``(x_size_m, y_size_m)`` from ``size_m`` for a ``(rows, cols)`` grid.

    ``size_m`` is ``None`` (``default_width_m`` wide), a width in metres, or a
    ``(width, height)`` pair. A lone width gives square pixels: height = width * rows / cols.
    """
    rows, cols = shape
    if size_m is None:
        w = default_width_m
        return w, w * rows / cols
    if np.ndim(size_m) == 0:
        w = _positive(size_m, "size_m")
        return w, w * rows / cols
    vals = list(np.ravel(np.asarray(size_m, dtype=object)))
    if len(vals) != 2:
        raise InputError(f"size_m must be a width or a (width, height) pair in metres, got {size_m!r}")
    return _positive(vals[0], "size_m width"), _positive(vals[1], "size_m height")


@dataclass(frozen=True, eq=False)
class Specimen:
    """A height map in metres over a physical area.

    Parameters
    ----------
    z_m : ndarray, shape (rows, cols)
        Heights in metres (stored as a read-only float64 copy); row 0 is the top of the image.
    x_size_m, y_size_m : float
        Physical width and height of the imaged area in metres.
    source : str, optional
        File it was read from (or a description such as ``"synthetic:grating"``).
    channel : str
        Name of the channel (e.g. ``"Scan forward/Topography"``).
    metadata : dict
        Whatever else the reader or generator knew (units found, scaling, parameters, seed...).

    Raises
    ------
    ValueError
        Shape outside ``MIN_SIDE``..``MAX_PIXELS``, non-finite or constant heights, or a
        non-positive size.
    """

    z_m: np.ndarray
    x_size_m: float
    y_size_m: float
    source: str | None = None
    channel: str = "height"
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        z = np.asarray(self.z_m)
        if z.ndim != 2:
            raise InputError(f"heights must be a 2-D array (rows x columns), got {z.ndim}-D "
                             f"shape {z.shape}")
        if not (np.issubdtype(z.dtype, np.floating) or np.issubdtype(z.dtype, np.integer)) \
                or z.dtype == np.bool_:
            raise InputError(f"heights must be real numbers in metres, got dtype {z.dtype}")
        check_shape(z.shape, "height map")
        z = np.array(z, dtype=np.float64, order="C", copy=True)
        check_heights(z, "height map")
        z.setflags(write=False)
        object.__setattr__(self, "z_m", z)
        object.__setattr__(self, "x_size_m", _positive(self.x_size_m, "x_size_m"))
        object.__setattr__(self, "y_size_m", _positive(self.y_size_m, "y_size_m"))
        object.__setattr__(self, "metadata", dict(self.metadata))

    @property
    def shape(self):
        """``(rows, cols)`` of the height map."""
        return self.z_m.shape

    @property
    def pixel_size_m(self):
        """``(dy, dx)`` in metres: ``y_size_m / rows`` and ``x_size_m / cols`` (may differ)."""
        rows, cols = self.z_m.shape
        return self.y_size_m / rows, self.x_size_m / cols

    @property
    def z_range_m(self):
        """Peak-to-peak height in metres."""
        return float(self.z_m.max() - self.z_m.min())

    def summary(self):
        """One-line description: shape, physical size, pixel size and height range."""
        dy, dx = self.pixel_size_m
        return (f"{self.shape[0]} x {self.shape[1]} px over {_fmt_len(self.x_size_m)} x "
                f"{_fmt_len(self.y_size_m)} (pixel {_fmt_len(dx)} x {_fmt_len(dy)}), "
                f"z range {self.z_range_m * 1e9:.3g} nm, channel {self.channel!r}")

    def resampled(self, shape, order=1):
        """The same area on a new ``(rows, cols)`` pixel grid (e.g. ``(512, 512)``).

        Uses ``skimage.transform.resize`` with pixel areas aligned (the outer pixel edges stay
        at the edges of the physical area, so ``x_size_m``/``y_size_m`` are unchanged and only
        the pixel size changes), ``mode="edge"``, spline ``order`` 1 (bilinear: no ringing at the
        steps of gratings; 3 gives bicubic) and, when an axis is shrunk, Gaussian anti-aliasing
        (skimage's default sigma ``(factor - 1) / 2``).

        Raises
        ------
        ValueError
            For a target shape outside ``MIN_SIDE``..``MAX_PIXELS``.
        """
        from skimage.transform import resize  # scikit-image: ~0.5 s of import, only to resample

        if np.ndim(shape) != 1 or len(shape) != 2:
            raise InputError(f"shape must be (rows, cols), got {shape!r}")
        rows, cols = check_shape(shape, "resampled grid")
        if (rows, cols) == self.shape:
            return self
        anti_alias = rows < self.shape[0] or cols < self.shape[1]
        z = resize(self.z_m, (rows, cols), order=order, mode="edge", anti_aliasing=anti_alias,
                   preserve_range=True)
        meta = dict(self.metadata)
        meta["resampled_from"] = list(self.shape)
        return Specimen(z, self.x_size_m, self.y_size_m, self.source, self.channel, meta)

    def levelled(self, how="plane+rows"):
        """A copy levelled by the entry ``how`` of :data:`afmscan.io.level.LEVELLING` (default: plane
        fit, then median-of-rows alignment); ``metadata["levelled"]`` is True."""
        z = apply_levelling(self.z_m, how)
        meta = dict(self.metadata)
        meta["levelled"] = True
        return Specimen(z, self.x_size_m, self.y_size_m, self.source, self.channel, meta)


def specimen_from_array(z_m, x_size_m, y_size_m=None, source=None, channel="height", metadata=None):
    """A :class:`Specimen` from a height array in metres and its physical width (and height).

    ``y_size_m`` defaults to square pixels: ``x_size_m * rows / cols``.
    """
    z = np.asarray(z_m)
    if y_size_m is None and z.ndim == 2 and z.shape[1] > 0:
        y_size_m = _positive(x_size_m, "x_size_m") * z.shape[0] / z.shape[1]
    return Specimen(z, x_size_m, y_size_m if y_size_m is not None else x_size_m, source, channel,
                    dict(metadata or {}))


def override_size(p, size_m, x_size_m, y_size_m, shape, meta):
    """The physical size of a file that carries one: the file's wins over ``size_m``.

    ``size_m`` only fills in what a file lacks (PNG/TIFF/NPY), so that a caller may pass the
    same default for every format; when it is given here it is ignored and noted in
    ``metadata["size_m_ignored"]``.
    """
    meta["size_from"] = "file"
    if size_m is not None:
        meta["size_m_ignored"] = size_m if np.ndim(size_m) == 0 else list(np.ravel(size_m))
    return x_size_m, y_size_m


def is_length_unit(unit):
    """Whether ``unit`` (e.g. ``"nm"``, ``"um"``) names a length that :func:`length_factor` knows."""
    try:
        length_factor(unit, "")
        return bool(unit)
    except ValueError:
        return False


def length_factor(unit, what):
    """Metres per ``unit`` (``"m"``, ``"nm"``, ``"um"``, ``"µm"``...); ValueError if not a length."""
    u = (unit or "").strip()
    if u in ("", "m"):
        return 1.0
    try:
        return parse_length("1" + u)
    except ValueError:
        raise InputError(f"{what} has unit {u!r}, not a length; afmscan needs heights and sizes in "
                         f"a length unit (m, mm, um, nm, pm)") from None


#: extensions :func:`save_specimen` writes
SAVE_EXTENSIONS = (".png", ".npy", ".gwy", ".gsf", ".tif", ".tiff")


def height_png_bytes(spec):
    """A 16-bit greyscale PNG of ``spec`` that :func:`read_specimen` (and Gwyddion) read back.

    The data's minimum maps to 0 and its maximum to 65535 (Gwyddion's export convention); the
    ``Gwy::ZMin``/``Gwy::ZMax`` text keys give those two heights and ``Gwy::XReal``/
    ``Gwy::YReal`` the physical size (units ``Gwy::ZUnit``/``Gwy::XYUnit`` = ``m``), so the file
    carries its own scale for Gwyddion and afmscan; other tools see a plain 16-bit grey image.
    Height resolution: (max - min) / 65535.
    """
    z = spec.z_m
    lo, hi = float(z.min()), float(z.max())
    v = np.rint((z - lo) / (hi - lo) * 65535.0).astype(np.uint16)
    info = PngInfo()
    for k, val in (("Gwy::Title", spec.channel), ("Gwy::XReal", repr(spec.x_size_m)),
                   ("Gwy::YReal", repr(spec.y_size_m)), ("Gwy::XYUnit", "m"), ("Gwy::ZUnit", "m"),
                   ("Gwy::ZMin", repr(lo)), ("Gwy::ZMax", repr(hi))):
        info.add_text(k, str(val))
    buf = io.BytesIO()
    Image.fromarray(v).save(buf, format="PNG", pnginfo=info, optimize=True)
    return buf.getvalue()


def save_specimen(spec, path, overwrite=False, title=None):
    """Write ``spec`` to ``.npy`` (heights in metres only), ``.gwy``, ``.gsf``, ``.tif`` (float32 metres,
    with the size) or ``.png`` (16-bit, with Gwyddion's scale keys), atomically.

    ``.npy``/``.gwy``/``.gsf`` use ``afmscan.io.writers``; ``.png`` is a 16-bit height image
    (:func:`height_png_bytes`), not a rendered figure (``writers.write_png`` makes those).
    An ``.npy`` file keeps no physical size: note it alongside.

    Raises
    ------
    ValueError
        Unknown extension, or the file exists and ``overwrite`` is False.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in SAVE_EXTENSIONS:
        raise InputError(f"cannot write {p.name}: use a file name ending in " + ", ".join(SAVE_EXTENSIONS))
    if p.exists() and not overwrite:
        raise InputError(f"{p} exists; not overwriting it (give overwrite=True / --force)")
    title = title or spec.channel
    try:
        if ext == ".npy":
            return writers.write_npy(p, spec.z_m, overwrite=overwrite)
        if ext == ".gwy":
            return writers.write_gwy(p, spec.z_m, spec.x_size_m, spec.y_size_m, title, overwrite=overwrite)
        if ext == ".gsf":
            return writers.write_gsf(p, spec.z_m, spec.x_size_m, spec.y_size_m, title, overwrite=overwrite)
        if ext in (".tif", ".tiff"):
            return writers.write_tiff(p, spec.z_m, spec.x_size_m, spec.y_size_m, title, overwrite=overwrite)
        data = height_png_bytes(spec)
        return writers._atomic(p, lambda f: f.write(data), overwrite)
    except FileExistsError as exc:
        raise InputError(f"{exc}; give overwrite=True / --force") from None
