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
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".json":
            with open(path) as fh:
                d = json.load(fh)
            if channel not in d:
                chans = [k for k, v in d.items() if isinstance(v, dict) and "re" in v]
                raise InputError(f"FRF file {path} has no channel {channel!r}; it has {', '.join(chans)}")
            f = np.asarray(d["freqs_Hz"], float)
            G = np.asarray(d[channel]["re"], float) + 1j * np.asarray(d[channel]["im"], float)
            Ts = float(d["Ts"]) if "Ts" in d else None
        elif ext == ".csv":
            with open(path, newline="") as fh:
                rows = list(csv.DictReader(fh))
            f = np.array([float(r["freq_Hz"]) for r in rows])
            G = np.array([float(r["re"]) + 1j * float(r["im"]) for r in rows])
            Ts = None
            channel = os.path.basename(path)
        else:
            raise InputError(f"unsupported FRF file type {ext!r}; use .json or .csv")
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise InputError(f"malformed FRF file {path}: {exc}") from None
    if f.shape != G.shape or f.size < 2 or not np.all(np.isfinite(f)) or not np.all(np.isfinite(G)):
        raise InputError(f"FRF file {path}: frequencies and responses must be finite and of equal length")
    return MeasuredFRF(f, G, Ts, channel)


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
