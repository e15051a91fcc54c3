"""Measured samples on disk: the CSV a simulated scan writes and the files ``reconstruct`` reads.

* :func:`write_samples_csv` writes a scan's samples (``afmscan scan --samples``, ``afmscan
  image``'s ``samples.csv``), atomically.
* :func:`read_samples` reads a user's own sub-sampled measurements: that CSV (or any CSV with
  ``row``, ``col``, ``height`` columns) or a mask-plus-values ``.npz``.
"""

from __future__ import annotations

import csv
import os

import numpy as np

from .._shared.errors import InputError
from .._shared.fileio import atomic_open

__all__ = ["SAMPLE_COLUMNS", "CSV_COLUMNS", "write_samples_csv", "read_samples"]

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
        ``height_m`` and the other :data:`SAMPLE_COLUMNS`.
    force : bool
        Replace an existing file.
    """
    cols = {"height": samples["height_m"], **{k: samples[k] for k in SAMPLE_COLUMNS if k != "height"}}
    n = len(cols["row"])
    with atomic_open(path, "w", overwrite=force, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(SAMPLE_COLUMNS)
        data = np.column_stack([np.asarray(cols[k], float) for k in SAMPLE_COLUMNS]) if n else np.zeros((0, 9))
        for rec in data:
            w.writerow([f"{v:.10g}" if k not in ("target",) else str(int(v)) for k, v in zip(SAMPLE_COLUMNS, rec)])


def _read_csv(path):
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise InputError(f"{path}: empty file, expected a header with columns "
                             f"{', '.join(CSV_COLUMNS)}") from None
        names = [h.strip().lower() for h in header]
        missing = [c for c in CSV_COLUMNS if c not in names]
        if missing:
            raise InputError(f"{path}: missing column(s) {', '.join(missing)} "
                             f"(found: {', '.join(names) or 'none'})")
        use = [names.index(c) for c in CSV_COLUMNS]
        data = []
        for lineno, rec in enumerate(reader, start=2):
            if not rec or all(not x.strip() for x in rec):
                continue
            try:
                data.append([float(rec[i]) for i in use])
            except (IndexError, ValueError):
                raise InputError(f"{path}, line {lineno}: cannot read row, col and height "
                                 f"as numbers") from None
    if not data:
        raise InputError(f"{path}: no samples after the header")
    arr = np.asarray(data, dtype=np.float64)
    return arr[:, 2], arr[:, 0], arr[:, 1], None


def _read_npz(path):
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise InputError(f"{path}: not a readable .npz file ({type(exc).__name__})") from None
    with z:
        if "mask" not in z.files or "values" not in z.files:
            raise InputError(f"{path}: an .npz needs arrays 'mask' and 'values' "
                             f"(found: {', '.join(z.files) or 'none'})")
        mask = np.asarray(z["mask"])
        vals = np.asarray(z["values"], dtype=np.float64)
    if mask.ndim != 2 or mask.dtype != bool:
        raise InputError(f"{path}: 'mask' must be a 2-D boolean array, got {mask.dtype} {mask.shape}")
    rows, cols = np.nonzero(mask)
    if vals.shape == mask.shape:
        vals = vals[mask]
    elif vals.ndim == 1 and vals.size == rows.size:
        pass
    else:
        raise InputError(f"{path}: 'values' must be shaped like 'mask' {mask.shape} or be 1-D "
                         f"with one value per True pixel ({rows.size}), got {vals.shape}")
    return vals, rows.astype(np.float64), cols.astype(np.float64), mask.shape


def read_samples(path):
    """Read measured heights and where they were taken.

    Parameters
    ----------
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
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such samples file: {path}")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".csv":
        return _read_csv(path)
    if ext == ".npz":
        return _read_npz(path)
    raise InputError(f"{path}: samples must be a .csv (row, col, height) or .npz (mask, values) file")
