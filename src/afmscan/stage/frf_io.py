"""Measured frequency-response (FRF) files: the shared JSON layout and a plain CSV.

JSON (the layout of ``npxy100a_x_frf.json``)::

    {"Ts": 4e-05, "freqs_Hz": [...], "<channel>": {"re": [...], "im": [...]}, ...}

CSV: a header line ``freq_Hz,re,im`` then one row per frequency.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from .._shared.fileio import atomic_open
from .._shared.budget import check_budget
import io

__all__ = ["MeasuredFRF", "load_frf", "save_frf_csv", "save_frf_json", "save_frf", "relative_error_stats",
           "fit_to_measured"]


@dataclass(frozen=True)
class MeasuredFRF:
    """A measured SISO frequency response.

    Attributes
    ----------
    freqs_Hz : ndarray
    response : ndarray of complex
        Output per input (e.g. sensor V per control V) at each frequency.
    Ts_s : float or None
        Sample period of the measurement, if known.
    channel : str
    """

    freqs_Hz: np.ndarray
    response: np.ndarray
    Ts_s: float | None = None
    channel: str = ""


def load_frf(path, channel="G_uz2stage") -> MeasuredFRF:
    """Read an FRF from the shared JSON layout or a ``freq_Hz,re,im`` CSV.

    Raises
    ------
    ValueError
        If the file is missing, malformed, or lacks ``channel``.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"FRF file not found: {path}")
    if not os.path.isfile(path):
        raise InputError(f"FRF file {path} is not a regular file (a folder, device, pipe or socket)")
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".json", ".csv"):
        raise InputError(f"unsupported FRF file type {ext!r}; use .json or .csv")
    size = os.path.getsize(path)
    # parsed text costs ~ 30x its size in Python objects (lists of floats)
    check_budget(30 * size, 0, f"FRF file {path} ({size / 2**20:.0f} MiB)")
    with open(path, "rb") as fh:
        raw = fh.read()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InputError(f"FRF file {path}, line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x})") from None
    del raw
    if ext == ".json":
        f, G, Ts = _frf_from_json(text, path, channel)
    else:
        f, G = _frf_from_csv(text, path)
        Ts = None
        channel = os.path.basename(path)
    if f.size < 2:
        raise InputError(f"FRF file {path}: needs at least 2 frequencies, has {f.size}")
    if f.shape != G.shape:
        raise InputError(f"FRF file {path}: {f.size} frequencies but {G.size} responses; they must pair up")
    if not np.all(np.isfinite(f)) or not np.all(np.isfinite(G)):
        raise InputError(f"FRF file {path}: frequencies and responses must be finite numbers")
    return MeasuredFRF(f, G, Ts, channel)


def _numbers(v, what, path):
    """A 1-D float array from a JSON list of numbers (one line naming ``what`` otherwise)."""
    if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise InputError(f"FRF file {path}: {what} must be a list of numbers")
    return np.asarray(v, float)


def _frf_from_json(text, path, channel):
    try:
        d = json.loads(text)
    except RecursionError:
        raise InputError(f"FRF file {path}: JSON nested too deeply to be an FRF") from None
    except ValueError as exc:       # JSONDecodeError
        raise InputError(f"FRF file {path}: not valid JSON ({exc})") from None
    if not isinstance(d, dict):
        raise InputError(f"FRF file {path}: expected a JSON object with 'freqs_Hz' and channels, got a "
                         f"{type(d).__name__}")
    if channel not in d:
        chans = [k for k, v in d.items() if isinstance(v, dict) and "re" in v]
        raise InputError(f"FRF file {path} has no channel {channel!r}; it has "
                         + (", ".join(chans) if chans else "no channels (objects with 're' and 'im')"))
    if "freqs_Hz" not in d:
        raise InputError(f"FRF file {path} has no 'freqs_Hz' list")
    ch = d[channel]
    if not isinstance(ch, dict) or "re" not in ch or "im" not in ch:
        raise InputError(f"FRF file {path}: channel {channel!r} must be an object with 're' and 'im' lists")
    f = _numbers(d["freqs_Hz"], "'freqs_Hz'", path)
    re_, im_ = _numbers(ch["re"], f"{channel!r} 're'", path), _numbers(ch["im"], f"{channel!r} 'im'", path)
    if re_.shape != im_.shape or re_.shape != f.shape:
        raise InputError(f"FRF file {path}: 'freqs_Hz' has {f.size} values, {channel!r} 're' {re_.size} and "
                         f"'im' {im_.size}; they must have one value per frequency")
    Ts = None
    if "Ts" in d:
        try:
            Ts = float(d["Ts"])
            if not (np.isfinite(Ts) and Ts > 0):
                raise ValueError
        except (TypeError, ValueError):
            raise InputError(f"FRF file {path}: 'Ts' must be a positive number of seconds, got {d['Ts']!r}") from None
    return f, re_ + 1j * im_, Ts


def _frf_from_csv(text, path):
    old = csv.field_size_limit(1 << 16)
    try:
        reader = csv.DictReader(io.StringIO(text, newline=""))
        need = ("freq_Hz", "re", "im")
        if reader.fieldnames is None or any(k not in reader.fieldnames for k in need):
            raise InputError(f"FRF file {path}: a CSV FRF needs the columns freq_Hz, re, im (found: "
                             f"{', '.join(reader.fieldnames or []) or 'none'})")
        f, G = [], []
        for r in reader:
            try:
                f.append(float(r["freq_Hz"]))
                G.append(float(r["re"]) + 1j * float(r["im"]))
            except (TypeError, ValueError):
                bad = next((f"{k} = {r[k]!r}" for k in need if not _is_number(r.get(k))), "a missing value")
                raise InputError(f"FRF file {path}, line {reader.line_num}: {bad} is not a number") from None
    except csv.Error as exc:
        raise InputError(f"FRF file {path}: not a valid CSV ({exc})") from None
    finally:
        csv.field_size_limit(old)
    return np.asarray(f), np.asarray(G)


def _is_number(v):
    try:
        float(v)
        return True
    except (TypeError, ValueError):
        return False


def save_frf_csv(frf: MeasuredFRF, path, overwrite=False):
    """Write ``frf`` as a ``freq_Hz,re,im`` CSV (atomically)."""
    path = os.fspath(path)
    with atomic_open(path, "w", overwrite=overwrite, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["freq_Hz", "re", "im"])
        for f, g in zip(frf.freqs_Hz, frf.response):
            w.writerow([repr(float(f)), repr(float(g.real)), repr(float(g.imag))])


def save_frf_json(frf: MeasuredFRF, path, channel="G_uz2stage", description="", overwrite=False):
    """Write ``frf`` in the shared JSON layout (atomically), readable by :func:`load_frf`.

    Parameters
    ----------
    frf : MeasuredFRF
    path : str or path-like
        Output ``.json`` file.
    channel : str, optional
        Channel key (default ``"G_uz2stage"``, control V to position sensor V, the
        channel :func:`load_frf` reads by default).
    description : str, optional
    """
    path = os.fspath(path)
    if not path.lower().endswith(".json"):
        raise InputError(f"JSON FRF files end in .json, got {path!r}")
    d = {"description": description or frf.channel,
         "freqs_Hz": [float(v) for v in frf.freqs_Hz],
         channel: {"re": [float(v) for v in np.real(frf.response)],
                   "im": [float(v) for v in np.imag(frf.response)]}}
    if frf.Ts_s is not None:
        d["Ts"] = float(frf.Ts_s)
    with atomic_open(path, "w", overwrite=overwrite) as fh:
        json.dump(d, fh)


def save_frf(frf: MeasuredFRF, path, overwrite=False):
    """Write ``frf`` as JSON or CSV according to the extension of ``path``."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext == ".json":
        return save_frf_json(frf, path, overwrite=overwrite)
    if ext == ".csv":
        return save_frf_csv(frf, path, overwrite=overwrite)
    raise InputError(f"unsupported FRF file type {ext!r}; use .json or .csv")


def fit_to_measured(axis, frf: MeasuredFRF, band_Hz=(10.0, 5000.0)):
    """Relative error of an axis model's frequency response against a measured FRF
    (:func:`relative_error_stats` over ``band_Hz``)."""
    return relative_error_stats(axis.frequency_response(frf.freqs_Hz), frf.response, frf.freqs_Hz, band_Hz)


def relative_error_stats(G_model, G_meas, freqs_Hz, band_Hz=(10.0, 5000.0)):
    """Median and max of ``|G_model - G_meas| / |G_meas|`` over a frequency band.

    Returns
    -------
    dict
        ``median_rel_error``, ``max_rel_error``, ``band_Hz``, ``n_points``.
    """
    f = np.asarray(freqs_Hz, float)
    sel = (f >= band_Hz[0]) & (f <= band_Hz[1])
    if not np.any(sel):
        raise InputError(f"no FRF points inside {band_Hz[0]}-{band_Hz[1]} Hz")
    e = np.abs(np.asarray(G_model)[sel] - np.asarray(G_meas)[sel]) / np.abs(np.asarray(G_meas)[sel])
    return {"median_rel_error": float(np.median(e)), "max_rel_error": float(np.max(e)),
            "band_Hz": [float(band_Hz[0]), float(band_Hz[1])], "n_points": int(sel.sum())}
