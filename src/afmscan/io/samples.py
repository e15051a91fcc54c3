"""Measured samples on disk: the CSV a simulated scan writes and the files ``reconstruct`` reads.

* :func:`write_samples_csv` writes a scan's samples (``afmscan scan --samples``, ``afmscan
  image``'s ``samples.csv``), atomically.
* :func:`read_samples` reads a user's own sub-sampled measurements: that CSV (or any CSV with
  ``row``, ``col``, ``height`` columns) or a mask-plus-values ``.npz``.
"""

from __future__ import annotations

import csv
import io
import os

import numpy as np

from .._shared.errors import InputError
from .._shared.fileio import atomic_open
from .._shared.budget import check_budget
from .._shared.npz import check_npz_budget
from .._shared.validate import check_shape
import os as _os

__all__ = ["SAMPLE_COLUMNS", "CSV_COLUMNS", "write_samples_csv", "write_samples_xyz", "write_samples_gxyzf",
           "gxyzf_bytes", "samples_xyz", "read_samples"]

#: ``row``/``col``: measured position (pixel units, fractional); ``height``: metres;
#: ``true_*``: where the stage really was; ``planned_*``: the pixel the plan asked for;
#: ``t_s``: time of the measurement from the start of the scan; ``target``: plan index.
SAMPLE_COLUMNS = ("row", "col", "height", "true_row", "true_col", "planned_row", "planned_col",
                  "t_s", "target")

#: Required CSV columns when reading (any order, extra columns ignored): pixel row, pixel
#: column (fractional allowed) and height in metres.
CSV_COLUMNS = ("row", "col", "height")


def write_samples_csv(path, samples, force=False):
    """Write a :class:`~afmscan.sim.scan.ScanResult`'s ``samples`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
    samples : dict of array_like
        ``height_m`` and the other :data:`SAMPLE_COLUMNS`; an adaptive scan's ``round`` (the
        round each sample was measured in, from 0) is written as a last column.
    force : bool
        Replace an existing file.
    """
    names = SAMPLE_COLUMNS + (("round",) if "round" in samples else ())
    cols = {"height": samples["height_m"], **{k: samples[k] for k in names if k != "height"}}
    n = len(cols["row"])
    data = np.column_stack([np.asarray(cols[k], float) for k in names]) if n else np.zeros((0, len(names)))
    fmt = ["%d" if k in ("target", "round") else "%.10g" for k in names]
    # the csv module's dialect (comma, CRLF), written by numpy a whole array at a time
    with atomic_open(path, "w", overwrite=force, newline="") as fh:
        fh.write(",".join(names) + "\r\n")
        if n:
            np.savetxt(fh, data, fmt=fmt, delimiter=",", newline="\r\n")


#: Bytes of memory one CSV sample costs while it is parsed (a list of three floats), for the budget.
_CSV_BYTES_PER_ROW = 120
#: Longest CSV field accepted (a number is at most a few dozen characters).
_CSV_MAX_FIELD = 1 << 16


def samples_xyz(samples, pixel_size_m):
    """The ``(n, 3)`` array ``x, y, z`` in metres of a scan's measured samples.

    ``x = (col + 0.5) dx`` and ``y = (row + 0.5) dy`` from the measured (fractional) pixel
    position, with the origin at the top-left corner of the image and y growing downwards
    (Gwyddion's data-field coordinates, row 0 at the top), so that rasterising the points in
    Gwyddion puts them back on the image's pixels; ``z = height_m``.
    """
    dy, dx = (pixel_size_m, pixel_size_m) if np.ndim(pixel_size_m) == 0 else pixel_size_m
    row = np.asarray(samples["row"], float)
    col = np.asarray(samples["col"], float)
    return np.column_stack([(col + 0.5) * float(dx), (row + 0.5) * float(dy),
                            np.asarray(samples["height_m"], float)])


def write_samples_xyz(path, samples, pixel_size_m, force=False):
    """Write a scan's samples as Gwyddion XYZ text (``x y z`` in metres per line), atomically.

    Gwyddion imports it with File > Open, "XYZ data" (then rasterises the points onto a grid);
    see :func:`samples_xyz` for the coordinates. Two ``#`` comment lines head the file.
    """
    xyz = samples_xyz(samples, pixel_size_m)
    with atomic_open(path, "w", overwrite=force, newline="\n") as fh:
        fh.write("# afmscan samples: x y z in metres at the measured positions (origin: top-left corner, "
                 "y downwards)\n")
        fh.write(f"# {len(xyz)} points\n")
        np.savetxt(fh, xyz, fmt="%.9e", delimiter=" ")


def gxyzf_bytes(xyz, *, titles=("Height",), z_units=("m",), xy_unit="m", grid=None):
    r"""A Gwyddion XYZ Field (``.gxyzf``) file's bytes for points ``xyz``: ``(n, 2 + channels)``.

    The format Gwyddion detects and loads by itself (unlike plain XYZ text, whose import needs a
    person to pick it): the magic line ``Gwyddion XYZ Field 1.0``, ``name = value`` header lines
    (``NChannels``, ``NPoints``, ``XYUnits``, ``ZUnits<i>``, ``Title<i>`` and, when ``grid`` =
    ``(rows, cols)`` is given, the resolution hints ``XRes``/``YRes``), one to eight NUL bytes
    that align the data to a multiple of 8, then per point ``x, y, z1, ..., zN`` as
    little-endian float64 (Gwyddion user guide, "Simple XYZ Files").

    Examples
    --------
    >>> b = gxyzf_bytes(np.array([[0.0, 0.0, 1e-9], [1e-8, 0.0, 2e-9]]))
    >>> b.split(b"\n")[0], len(b) % 8, b[b.index(b"\0") - 1:b.index(b"\0")]
    (b'Gwyddion XYZ Field 1.0', 0, b'\n')
    >>> np.frombuffer(b[-48:], "<f8").reshape(2, 3)[1, 2]
    np.float64(2e-09)
    """
    xyz = np.asarray(xyz, dtype="<f8")
    n_ch = xyz.shape[1] - 2
    if xyz.ndim != 2 or n_ch < 1 or len(titles) != n_ch or len(z_units) != n_ch:
        raise InputError(f"gxyzf: points must be (n, 2 + channels) with a title and unit per channel, got "
                         f"{xyz.shape}, {len(titles)} titles, {len(z_units)} units")
    lines = ["Gwyddion XYZ Field 1.0", f"NChannels = {n_ch}", f"NPoints = {xyz.shape[0]}", f"XYUnits = {xy_unit}"]
    for i, (t, u) in enumerate(zip(titles, z_units), start=1):
        lines += [f"ZUnits{i} = {u}", f"Title{i} = {t}"]
    if grid is not None:
        lines += [f"XRes = {int(grid[1])}", f"YRes = {int(grid[0])}"]
    head = ("\n".join(lines) + "\n").encode("utf-8")
    pad = 8 - len(head) % 8                 # one to eight NULs
    return head + b"\0" * pad + np.ascontiguousarray(xyz).tobytes()


def write_samples_gxyzf(path, samples, pixel_size_m, grid=None, force=False):
    """Write a scan's samples as a Gwyddion XYZ Field (``.gxyzf``), atomically.

    Every measured sample at its measured position (the coordinates of :func:`samples_xyz`),
    with the heights as the channel ``Height`` in metres; Gwyddion opens it without being told
    the format (File > Open) and rasterises it onto ``grid`` = ``(rows, cols)`` if given.
    """
    data = gxyzf_bytes(samples_xyz(samples, pixel_size_m), grid=grid)
    with atomic_open(path, "wb", overwrite=force) as fh:
        fh.write(data)


def _read_csv(path, channel=None):
    height_col = (channel or "height").strip().lower()
    size = _os.path.getsize(path)
    # a row is at least "r,c,h\n" (6 bytes)
    check_budget(size / 6 * _CSV_BYTES_PER_ROW, 0, f"{path} ({size} bytes, up to {size // 6} samples)")
    raw = open(path, "rb").read()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InputError(f"{path}, line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x}); save the "
                         f"samples as a UTF-8 or ASCII CSV") from None
    del raw
    old_limit = csv.field_size_limit(_CSV_MAX_FIELD)
    lineno = 1
    try:
        reader = csv.reader(io.StringIO(text, newline=""))
        try:
            header = next(reader)
        except StopIteration:
            raise InputError(f"{path}: empty file, expected a header with columns "
                             f"row, col, {height_col}") from None
        names = [h.strip().lower() for h in header]
        need = ("row", "col", height_col)
        missing = [c for c in need if c not in names]
        if missing:
            raise InputError(f"{path}: missing column(s) {', '.join(missing)} "
                             f"(found: {', '.join(names) or 'none'})")
        use = [names.index(c) for c in need]
        data = []
        for lineno, rec in enumerate(reader, start=2):
            if not rec or all(not x.strip() for x in rec):
                continue
            try:
                vals = [float(rec[i]) for i in use]
            except (IndexError, ValueError):
                raise InputError(f"{path}, line {lineno}: cannot read row, col and {height_col} "
                                 f"as numbers") from None
            if not (np.isfinite(vals[0]) and np.isfinite(vals[1])):
                raise InputError(f"{path}, line {lineno}: row and col must be finite pixel positions, got "
                                 f"{rec[use[0]]!r}, {rec[use[1]]!r}")
            data.append(vals)
    except csv.Error as exc:
        raise InputError(f"{path}, line {reader.line_num}: not a valid CSV ({exc}); a field is at most "
                         f"{_CSV_MAX_FIELD} characters") from None
    finally:
        csv.field_size_limit(old_limit)
    if not data:
        raise InputError(f"{path}: no samples after the header")
    arr = np.asarray(data, dtype=np.float64)
    return arr[:, 2], arr[:, 0], arr[:, 1], None


def _read_npz(path, channel=None):
    values_key = channel or "values"
    heads = check_npz_budget(path)          # sizes from the headers: a small zip can inflate to gigabytes
    if "mask" not in heads or values_key not in heads:
        raise InputError(f"{path}: an .npz needs arrays 'mask' and {values_key!r} "
                         f"(found: {', '.join(heads) or 'none'})")
    if len(heads["mask"][0]) != 2:
        raise InputError(f"{path}: 'mask' must be a 2-D boolean array, got shape {heads['mask'][0]}")
    check_shape(heads["mask"][0], f"{path} 'mask'")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise InputError(f"{path}: not a readable .npz file ({type(exc).__name__})") from None
    with z:
        try:
            mask = np.asarray(z["mask"])
            raw = np.asarray(z[values_key])
        except Exception as exc:     # zipfile, zlib and numpy raise many types on corrupt members
            raise InputError(f"{path}: corrupt .npz member ({type(exc).__name__})") from None
    if not (np.issubdtype(raw.dtype, np.floating) or np.issubdtype(raw.dtype, np.integer)):
        raise InputError(f"{path}: {values_key!r} holds {raw.dtype} values, not heights in metres (numbers)")
    vals = raw.astype(np.float64)
    if mask.ndim != 2 or mask.dtype != bool:
        raise InputError(f"{path}: 'mask' must be a 2-D boolean array, got {mask.dtype} {mask.shape}")
    rows, cols = np.nonzero(mask)
    if vals.shape == mask.shape:
        vals = vals[mask]
    elif vals.ndim == 1 and vals.size == rows.size:
        pass
    else:
        raise InputError(f"{path}: {values_key!r} must be shaped like 'mask' {mask.shape} or be 1-D "
                         f"with one value per True pixel ({rows.size}), got {vals.shape}")
    return vals, rows.astype(np.float64), cols.astype(np.float64), mask.shape


def read_samples(path, channel=None):
    """Read measured heights and where they were taken.

    Parameters
    ----------
    channel : str, optional
        The CSV column (default ``height``) or the NPZ array (default ``values``) that holds
        the heights, e.g. a second channel recorded beside the first.
    path : str or os.PathLike
        ``.csv`` with a header naming the columns ``row``, ``col`` (pixel units, fractional
        allowed) and ``height`` (metres), in any order; other columns are ignored.
        Or ``.npz`` with ``mask`` (bool, shape (H, W), True where measured) and ``values``
        (heights in metres, either shaped (H, W) — read where ``mask`` is True — or 1-D
        with one value per True pixel in row-major order, i.e. ``np.nonzero(mask)`` order).

    Returns
    -------
    values, rows, cols : ndarray of float64
        Heights (metres) and positions (pixels). Not yet checked against a shape or for
        NaN: :func:`afmscan.recon.operators.sample_set` does that.
    shape : tuple of int or None
        The mask's shape for ``.npz``; None for CSV.

    Raises
    ------
    FileNotFoundError
        When the file does not exist.
    InputError
        For an unknown extension, missing columns or keys, or unreadable numbers.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"no such samples file: {path}")
    if not os.path.isfile(path):
        raise InputError(f"samples file {path} is not a regular file (a folder, device, pipe or socket)")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".csv":
        return _read_csv(path, channel)
    if ext == ".npz":
        return _read_npz(path, channel)
    raise InputError(f"{path}: samples must be a .csv (row, col, height) or .npz (mask, values) file")
