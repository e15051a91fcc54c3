"""Instrument profiles: everything about the microscope that is not the x-y stage, in one file.

A profile is a TOML file naming every parameter of the instrument model with its value, its
unit and where the value came from: the state machine's timing (:class:`ScanTiming`: settle
test, engage, pre-scan, tip-up, the time a move takes beyond settling, the z loop's bandwidth,
white height noise) and the height errors (:class:`afmscan.sim.z_errors.ZErrors`: tip radius,
coloured z noise, z drift, per-path tilt, engage transient and xy jitter). Two ship with
afmscan:

``npxy100a-2019`` (the default)
    Calibrated on the published 2019-04-26 runs of the seed authors' instrument (the NPXY100A
    stage under MPC on an Agilent 5400, CS-20NG grating, 10 % and 15 % μ-paths, 1-8 Hz;
    ``shared/data/instrument/npxy100a_cs20ng_2019.json``). Other runs of that instrument are
    kept back to check it.
``ideal``
    The simulation as it was before instrument profiles: 1 kHz z loop, 0.1 nm white noise, no
    drift, tip or per-path artefacts; it reproduces the earlier numbers bit for bit.

A file of the same form (``--instrument FILE.toml``) describes a user's own instrument;
``afmscan calibrate`` fits its drift and noise from two rasters.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field, fields, replace

from .._shared.errors import InputError
from .scan import ScanTiming
from .z_errors import ZErrors
import json
import math

__all__ = ["Instrument", "load_instrument", "instrument_names", "DEFAULT_INSTRUMENT", "PROFILE_DIR",
           "instrument_toml"]

PROFILE_DIR = os.path.join(os.path.dirname(__file__), "profiles")
DEFAULT_INSTRUMENT = "npxy100a-2019"
#: A profile file is a few kB; anything much larger is not one (a read bounded by this).
_MAX_PROFILE_BYTES = 1 << 20

_TIMING = {f.name: f.type for f in fields(ScanTiming) if f.name != "line_rate_Hz"}
_Z = {f.name: f.type for f in fields(ZErrors)}
#: The optional parameters (None when a profile leaves them out) and their units.
_OPTIONAL = {"timing.z_descent_max_m_per_s": ("m/s", "left out of the profile: a linear z loop, no bound on its fall")}


@dataclass(frozen=True)
class Instrument:
    """An instrument profile: timing and height errors, with each parameter's unit and source.

    Attributes
    ----------
    name : str
    description : str
    timing : ScanTiming
        The state machine's timing and the z loop (its ``line_rate_Hz`` is the run's to set).
    z : ZErrors
        The height-error sources.
    sources : dict
        ``{"timing.NAME" | "z.NAME": {"unit": str, "source": str}}`` for every parameter the
        file sets (parameters it leaves out keep afmscan's defaults, which are the ``ideal`` ones).
    path : str
        The file it was read from.
    """

    name: str
    description: str
    timing: ScanTiming
    z: ZErrors
    sources: dict = field(default_factory=dict, compare=False, repr=False)
    path: str = field(default="", compare=False)

    def with_line_rate(self, line_rate_Hz):
        """The timing at a line rate (the run's, not the profile's)."""
        return replace(self.timing, line_rate_Hz=float(line_rate_Hz))

    def summary(self):
        """JSON-friendly: name, file, and every parameter's value, unit and source."""
        out = {"name": self.name, "description": self.description, "file": self.path, "parameters": {}}
        for group, obj, names in (("timing", self.timing, _TIMING), ("z", self.z, _Z)):
            for k in names:
                meta = self.sources.get(f"{group}.{k}", {})
                if getattr(obj, k) is None and not meta and f"{group}.{k}" in _OPTIONAL:
                    unit, source = _OPTIONAL[f"{group}.{k}"]
                    meta = {"unit": unit, "source": source}
                out["parameters"][f"{group}.{k}"] = {"value": getattr(obj, k), **meta}
        return out


def instrument_names():
    """The profiles shipped with afmscan."""
    return sorted(f[:-5] for f in os.listdir(PROFILE_DIR) if f.endswith(".toml"))


def _read_toml(path):
    try:
        st = os.stat(path)
    except OSError:
        raise InputError(f"--instrument {path}: no such file or profile; shipped profiles: "
                         f"{', '.join(instrument_names())}") from None
    if not os.path.isfile(path):
        raise InputError(f"--instrument {path} is not a regular file")
    if st.st_size > _MAX_PROFILE_BYTES:
        raise InputError(f"--instrument {path} is {st.st_size} bytes; a profile is at most {_MAX_PROFILE_BYTES}")
    with open(path, "rb") as fh:
        data = fh.read(_MAX_PROFILE_BYTES + 1)
    try:
        return tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"--instrument {path}: not a valid TOML file ({str(exc).splitlines()[0]})") from None


def _parameters(path, doc, group, names):
    out, sources = {}, {}
    table = doc.get(group, {})
    if not isinstance(table, dict):
        raise InputError(f"{path}: [{group}] must be a table of parameters")
    for k, entry in table.items():
        if k not in names:
            raise InputError(f"{path}: unknown parameter {group}.{k}; known: {', '.join(sorted(names))}")
        if not isinstance(entry, dict) or "value" not in entry:
            raise InputError(f"{path}: {group}.{k} must be a table with value, unit and source")
        v = entry["value"]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"{path}: {group}.{k} = {v!r} is not a number")
        if names[k] in ("int", int) and float(v) != int(v):
            raise InputError(f"{path}: {group}.{k} = {v!r} must be a whole number")
        out[k] = int(v) if names[k] in ("int", int) else float(v)
        sources[f"{group}.{k}"] = {"unit": str(entry.get("unit", "")), "source": str(entry.get("source", ""))}
    return out, sources


def load_instrument(name_or_path=None):
    """Read an instrument profile: a shipped name (default :data:`DEFAULT_INSTRUMENT`) or a TOML file.

    Examples
    --------
    >>> load_instrument("ideal").z.tip_radius_m
    0.0
    >>> load_instrument().name
    'npxy100a-2019'
    """
    if isinstance(name_or_path, Instrument):
        return name_or_path
    key = DEFAULT_INSTRUMENT if name_or_path is None else str(name_or_path)
    path = os.path.join(PROFILE_DIR, f"{key}.toml") if key in instrument_names() else key
    doc = _read_toml(path)
    unknown = set(doc) - {"name", "description", "timing", "z"}
    if unknown:
        raise InputError(f"{path}: unknown entries {', '.join(sorted(unknown))}; a profile has name, description, "
                         f"[timing] and [z]")
    t, st = _parameters(path, doc, "timing", _TIMING)
    z, sz = _parameters(path, doc, "z", _Z)
    try:
        timing, errors = ScanTiming(**t), ZErrors(**z)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    return Instrument(str(doc.get("name", os.path.basename(path))), str(doc.get("description", "")), timing, errors,
                      {**st, **sz}, os.path.abspath(path))


def _toml_value(v):
    return repr(float(v)) if isinstance(v, float) else str(int(v))


def instrument_toml(inst: Instrument):
    """The TOML text of a profile (what :func:`load_instrument` reads back to an equal profile)."""
    lines = [f"name = {json.dumps(inst.name)}", f"description = {json.dumps(inst.description)}"]
    for group, obj, names in (("timing", inst.timing, _TIMING), ("z", inst.z, _Z)):
        for k in names:
            if getattr(obj, k) is None:         # an optional parameter left out (its default)
                continue
            meta = inst.sources.get(f"{group}.{k}", {})
            lines += ["", f"[{group}.{k}]", f"value = {_toml_value(getattr(obj, k))}",
                      f"unit = {json.dumps(meta.get('unit', ''))}", f"source = {json.dumps(meta.get('source', ''))}"]
    return "\n".join(lines) + "\n"


def calibrated_profile(base, fit, line_time_s, cols, source, *, trace_fraction=0.5, name=None):
    """A profile with the z drift and z noise of a fit of two rasters (``afmscan calibrate``).

    Parameters
    ----------
    base : str or Instrument
        The profile the other parameters come from (as :func:`load_instrument` reads it).
    fit : DriftFit
        :func:`afmscan.recon.drift_fit.fit_drift_and_noise` of the two rasters.
    line_time_s : float
        The rasters' line period, seconds.
    cols : int
        Pixels per raster line.
    source : str
        Where the values come from (e.g. ``"afmscan calibrate A B (2024-05-01)"``), written as
        each replaced parameter's source.
    trace_fraction : float
        Part of the line period a line's pixels are recorded in (trace only: 0.5); with
        ``cols`` it gives the pixel dwell ``dt = trace_fraction * line_time_s / cols``.
    name : str, optional
        The new profile's name (default ``"<base> calibrated"``).

    Returns
    -------
    Instrument
        ``z.z_drift_m_per_s``, ``z.z_drift_random_walk_m_per_sqrt_s``, ``z.z_noise_m_rms`` and
        ``z.z_noise_correlation_s`` replaced, the last from the lag-1 autocorrelation
        ``rho = exp(-dt / tau)``, so ``tau = -dt / ln(rho)``; the timing's white
        ``height_noise_m_rms`` set to 0 (the fit holds all the noise). Where ``rho <= 0`` the
        noise is white: the rms goes to ``timing.height_noise_m_rms`` and the coloured noise is
        off. Values keep 4 significant digits (the fit is not better than that).

    Examples
    --------
    >>> import math
    >>> from types import SimpleNamespace
    >>> f = SimpleNamespace(drift_rate_m_per_s=7e-11, random_walk_m_per_sqrt_s=7e-10,
    ...                     noise_rms_m=6e-10, noise_lag1=math.exp(-1.0))
    >>> p = calibrated_profile("ideal", f, 1.0, 500, "test")
    >>> p.z.z_noise_correlation_s, p.timing.height_noise_m_rms       # tau = dt = 0.5 s / 500
    (0.001, 0.0)
    """
    inst = load_instrument(base)
    if not (line_time_s > 0 and int(cols) >= 1 and 0 < trace_fraction <= 1):
        raise InputError("line_time_s must be positive, cols at least 1 and trace_fraction in (0, 1]")

    def sig(v):
        return float(f"{float(v):.4g}")

    dt_px = trace_fraction * float(line_time_s) / int(cols)
    rho = float(fit.noise_lag1)
    coloured = 0.0 < rho < 1.0
    z = {"z_drift_m_per_s": (sig(fit.drift_rate_m_per_s), "m/s", ""),
         "z_drift_random_walk_m_per_sqrt_s": (sig(fit.random_walk_m_per_sqrt_s), "m/sqrt(s)", ""),
         "z_noise_m_rms": (sig(fit.noise_rms_m) if coloured else 0.0, "m",
                           "" if coloured else f": white noise (lag-1 {rho:.3f}), in timing.height_noise_m_rms"),
         "z_noise_correlation_s": (sig(-dt_px / math.log(rho)) if coloured else 0.0, "s",
                                   f": lag-1 autocorrelation {rho:.3f} at {dt_px * 1e3:.4g} ms per pixel, "
                                   f"tau = -dt / ln(rho)" if coloured else ": white noise")}
    white = (0.0 if coloured else sig(fit.noise_rms_m), "m",
             ": the coloured noise holds it all (z.z_noise_m_rms)" if coloured else
             f": white noise (lag-1 {rho:.3f})")
    sources = dict(inst.sources)
    for k, (_, unit, note) in z.items():
        sources[f"z.{k}"] = {"unit": unit, "source": source + note}
    sources["timing.height_noise_m_rms"] = {"unit": white[1], "source": source + white[2]}
    return Instrument(name or f"{inst.name} calibrated",
                      f"{inst.description}; z drift and noise from {source}" if inst.description else
                      f"z drift and noise from {source}",
                      replace(inst.timing, height_noise_m_rms=white[0]),
                      replace(inst.z, **{k: v[0] for k, v in z.items()}), sources, "")
