"""Does a continuous path's pitch alias the specimen's dominant period? (``afmscan compare``'s flag.)

A continuous path samples the surface densely along itself and only every ``pitch`` across its
passes, so across the passes it is a sampling at ``1 / pitch``. A spectral component of the
specimen at spatial frequency ``f`` is then indistinguishable, from the samples, from its aliases
``f - m / pitch`` (``m`` an integer). Two cases are flagged:

``nyquist``   ``pitch > period / 2``: the specimen's dominant period itself is under-sampled
              across the passes (the Nyquist criterion on the fundamental).
``harmonic``  a harmonic ``k >= 2`` of the dominant period that carries at least
              :data:`HARMONIC_POWER` of the fundamental's power lies within one cycle per field of
              a multiple of the pass frequency, ``|k / period - m / pitch| < 1 / field``: its alias
              has less than one period across the image, i.e. the passes see that harmonic at the
              same phase everywhere and no prior can tell it from a slow trend (what a square
              grating of 500 nm does to a square spiral of 101 nm pitch: 500 / 101 = 4.96, the
              fifth harmonic beats with the passes over 25 µm, five times the 5 µm field).

The path's pitch is measured on its positions, the same way for every pattern:
:func:`path_pitch`. The specimen's dominant period is the highest peak of its windowed 2-D
periodogram: :func:`dominant_period`.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from ..plan.paths import visited_mask
from ..recon.auto import span_extent

__all__ = ["dominant_period", "path_pitch", "path_aliasing", "HARMONIC_POWER", "PITCH_QUANTILE",
           "MIN_CYCLES", "MAX_HARMONIC"]

#: A harmonic counts when its power is at least this share of the fundamental's (a 50 % duty
#: square wave: 1/9, 1/25, 1/49, 1/81 for the 3rd to 9th harmonics, the 11th below).
HARMONIC_POWER = 0.01
#: The quantile of the pixels' distance to the path that sets its pitch (:func:`path_pitch`).
PITCH_QUANTILE = 0.95
#: The dominant period shows at least this many cycles across the field (lower frequencies are
#: trends and the window's leakage).
MIN_CYCLES = 2
#: Harmonics of the dominant period looked at.
MAX_HARMONIC = 11


def dominant_period(z_m, size_m, min_cycles=MIN_CYCLES):
    """The specimen's dominant spatial period, from the highest peak of its 2-D periodogram.

    The heights, mean removed, are windowed (Hann in both axes) and Fourier transformed; among
    the frequencies of at least ``min_cycles`` cycles across the field, the bin of most power is
    the dominant one (its position refined by a parabola through the log power of its
    neighbours along each axis).

    Parameters
    ----------
    z_m : ndarray (rows, cols)
        Heights in metres (row 0 at the top, columns along x).
    size_m : (float, float)
        ``(width, height)`` of the field, metres.
    min_cycles : float

    Returns
    -------
    dict
        ``period_m`` (1 / |f|), ``frequency_per_m`` ``(fx, fy)``, ``angle_deg`` (of the wave
        vector from the x axis), ``peak_share`` (the peak bin's share of the periodogram's power
        at and above ``min_cycles``), ``harmonic_power`` (``{k: power at k f / power at f}`` for
        ``k = 2 ..`` :data:`MAX_HARMONIC`, while ``k f`` is on the grid), and ``field_m``
        (the field's extent along the wave vector).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.arange(128) * 40e-9                    # 128 px over 5.12 um
    >>> z = 10e-9 * np.sign(np.sin(2 * np.pi * x / 512e-9))[None, :] * np.ones((64, 1))
    >>> d = dominant_period(z, (5.12e-6, 2.56e-6))
    >>> round(d["period_m"] * 1e9), d["angle_deg"]
    (512, 0.0)
    >>> 0.05 < d["harmonic_power"][3] < 0.2           # a square wave's third harmonic: 1/9
    True
    """
    z = np.asarray(z_m, float)
    if z.ndim != 2 or min(z.shape) < 4 or not np.all(np.isfinite(z)):
        raise InputError("the specimen must be a finite 2-D height map of at least 4 x 4 pixels")
    h, w = z.shape
    W, H = float(size_m[0]), float(size_m[1])
    win = np.outer(np.hanning(h), np.hanning(w))
    P = np.abs(np.fft.fft2((z - z.mean()) * win)) ** 2
    fy = np.fft.fftfreq(h, d=H / h)
    fx = np.fft.fftfreq(w, d=W / w)
    FX, FY = np.meshgrid(fx, fy)
    cycles = np.hypot(FX * W, FY * H)
    keep = cycles >= min_cycles
    if not np.any(keep) or not np.any(P[keep] > 0):
        return {"period_m": float("nan"), "frequency_per_m": [float("nan")] * 2, "angle_deg": float("nan"),
                "peak_share": 0.0, "harmonic_power": {}, "field_m": float("nan")}
    Pk = np.where(keep, P, -1.0)
    i, j = np.unravel_index(int(np.argmax(Pk)), P.shape)
    # one of the two conjugate peaks: the one with fx > 0 (or fy > 0 on the fx = 0 column)
    if fx[j] < 0 or (fx[j] == 0 and fy[i] < 0):
        i, j = (-i) % h, (-j) % w

    def refine(a, b, c):
        la, lb, lc = (np.log(max(v, 1e-300)) for v in (a, b, c))
        den = la - 2 * lb + lc
        return 0.0 if den >= 0 else float(np.clip(0.5 * (la - lc) / den, -0.5, 0.5))

    di = refine(P[(i - 1) % h, j], P[i, j], P[(i + 1) % h, j])
    dj = refine(P[i, (j - 1) % w], P[i, j], P[i, (j + 1) % w])
    f_x = (fx[j] + dj / W) if fx[j] != 0 or dj != 0 else 0.0
    f_y = (fy[i] + di / H) if fy[i] != 0 or di != 0 else 0.0
    f = float(np.hypot(f_x, f_y))
    ang = float(np.degrees(np.arctan2(f_y, f_x)))
    harm = {}
    for k in range(2, MAX_HARMONIC + 1):
        ii, jj = int(round(k * fy[i] * H)), int(round(k * fx[j] * W))
        if abs(ii) > h // 2 or abs(jj) > w // 2:
            break
        harm[k] = float(P[ii % h, jj % w] / P[i, j])
    u = np.array([f_x, f_y]) / f
    return {"period_m": 1.0 / f, "frequency_per_m": [float(f_x), float(f_y)], "angle_deg": ang + 0.0,
            "peak_share": float(P[i, j] * 2 / P[keep].sum()), "harmonic_power": harm,
            "field_m": float(abs(u[0]) * W + abs(u[1]) * H)}


def path_pitch(positions_m, shape, size_m, quantile=PITCH_QUANTILE):
    """A continuous path's pitch, metres: the spacing of its passes, measured the same way for every pattern.

    The distance from each pixel centre inside the path's extent (:func:`afmscan.recon.auto.span_extent` of the
    pixels it visits) to the nearest point of the path (its positions, at most a quarter pixel apart)
    is taken; passes ``p`` apart leave distances spread evenly over ``[0, p / 2]``, so
    ``2 Q(q) / q`` with ``Q(q)`` their ``q``-quantile is ``p`` for parallel passes. The
    quantile, not the maximum, keeps a few corners of the hull from setting it; on a path whose
    spacing varies (a rosette's petals, a Lissajous figure) it is the spacing of its sparse part.

    Parameters
    ----------
    positions_m : ndarray (n, 2)
        The path's ``(x, y)`` in metres from pixel (0, 0) (:attr:`PathPlan.positions_m`).
    shape : (int, int)
    size_m : (float, float)
        ``(width, height)`` of the field.
    quantile : float

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> rows = np.arange(0, 255, 10.5)                             # passes 10.5 px apart
    >>> y, x = np.repeat(rows, 1024), np.tile(np.linspace(0, 255, 1024), len(rows))
    >>> round(path_pitch(np.column_stack([x, y]) * 10e-9, (256, 256), (2.56e-6, 2.56e-6)) * 1e9)
    105
    """
    from scipy.spatial import cKDTree               # only here: compare's rows, not every import

    p = np.asarray(positions_m, float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise InputError("a path needs at least two (x, y) positions")
    if not (0 < quantile <= 1):
        raise InputError(f"quantile must be in (0, 1], got {quantile!r}")
    h, w = shape
    dx, dy = float(size_m[0]) / w, float(size_m[1]) / h
    step = np.hypot(*np.diff(p, axis=0).T)
    keep = max(1, int(0.25 * min(dx, dy) / max(float(np.median(step)), 1e-30)))
    pts = p[::keep]
    hull = span_extent(visited_mask(p, shape, size_m))
    r, c = np.nonzero(hull)
    dist, _ = cKDTree(pts).query(np.column_stack([c * dx, r * dy]))
    return float(2.0 * np.quantile(dist, quantile) / quantile)


def path_aliasing(pitch_m, period, harmonic_power=HARMONIC_POWER):
    """Whether a path of ``pitch_m`` aliases the specimen's dominant period (the module's two criteria).

    Parameters
    ----------
    pitch_m : float
        The path's pitch (:func:`path_pitch`).
    period : dict
        :func:`dominant_period`'s result.
    harmonic_power : float
        The least power, relative to the fundamental's, of a harmonic that counts.

    Returns
    -------
    dict
        ``aliased`` (bool), ``reason`` (``"nyquist"``, ``"harmonic k"`` or ``""``),
        ``pitch_m``, ``period_m``, ``passes_per_period`` (``period / pitch``) and, for a
        harmonic, its beat length ``beat_m`` (the alias's period).

    Examples
    --------
    >>> period = {"period_m": 500e-9, "field_m": 5e-6, "harmonic_power": {2: 0.0, 3: 0.11, 4: 0.0, 5: 0.04}}
    >>> path_aliasing(300e-9, period)["reason"]          # 300 nm > 250 nm
    'nyquist'
    >>> r = path_aliasing(100.85e-9, period)             # 500 / 100.85 = 4.96: the 5th harmonic
    >>> r["aliased"], r["reason"], round(r["beat_m"] * 1e6, 1)
    (True, 'harmonic 5', 11.9)
    >>> path_aliasing(210.4e-9, period)["aliased"]       # 500 / 210.4 = 2.38: no harmonic near
    False
    """
    P = float(period["period_m"])
    p = float(pitch_m)
    out = {"aliased": False, "reason": "", "pitch_m": p, "period_m": P,
           "passes_per_period": P / p if p > 0 else float("nan")}
    if not (np.isfinite(P) and np.isfinite(p) and p > 0):
        return out
    if p > P / 2:
        out.update(aliased=True, reason="nyquist")
        return out
    field = float(period.get("field_m", np.nan))
    for k, pw in sorted((period.get("harmonic_power") or {}).items()):
        if pw < harmonic_power:
            continue
        fk = int(k) / P
        m = max(1, int(round(fk * p)))
        beat = abs(fk - m / p)
        if np.isfinite(field) and beat < 1.0 / field:
            out.update(aliased=True, reason=f"harmonic {int(k)}", beat_m=1.0 / beat if beat > 0 else float("inf"))
            return out
    return out
