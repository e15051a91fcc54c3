"""Continuous scan paths: time-parametrised references the stage tracks with the tip engaged.

A continuous path is one reference position per control sample (``Ts_s``, 40 us on the
NPXY100A), in metres over the image field: ``x = col * dx``, ``y = row * dy`` from pixel
(0, 0), row 0 at the top. The field spans the pixel centres, ``[0, (cols - 1) dx] x
[0, (rows - 1) dy]``; every path stays inside it.

Patterns (see docs/patterns.md for the definitions, figures of merit and references):

``spiral``         Archimedean spiral ``r = p theta / 2 pi`` from the centre to the inscribed
                   circle, at constant linear velocity outside its first turn and constant
                   angular velocity inside it (where constant linear velocity would need an
                   unbounded angular rate); pitch ``p``.
``square-spiral``  rectangular spiral of legs ``p, p, 2p, 2p, ...`` from the centre out to the
                   field's edge, constant speed; pitch ``p``.
``lissajous``      ``x = sin(2 pi n u)``, ``y = sin(2 pi (n - 1) u)`` over the field, ``u`` in
                   [0, 1] linear in time (two pure tones); density ``n``.
``rosette``        two counter-rotating tones of equal amplitude, ``x + i y = R/2 (e^{2 pi i n u}
                   + e^{-2 pi i (n - 1) u})`` on the inscribed disc (``2 n - 1`` petals); ``n``.
``cycloid``        ``bands`` prolate-cycloid bands (a circle of radius ``rho = H / 2 bands``
                   rolling along x, advance ``d`` per turn), serpentine, joined by short
                   straight moves; advance ``d``.
``zigzag``         one top-to-bottom sweep of straight passes across the full width, each
                   rising ``delta``: a raster whose slow axis never stops; ``delta``.
``rotated-lines``  parallel lines at ``angle`` (default 30 degrees) ``s`` apart, clipped to the
                   field, scanned serpentine and joined along the field's edge; spacing ``s``.

Every path is traversed at a mean tip speed ``speed_m_per_s`` (its length over its
duration) with its natural time law: sinusoids stay sinusoids (Lissajous, rosette, the
cycloid's loops), straight legs run at constant speed, the spiral at constant linear
velocity. The spiral's constant-angular-velocity first turn makes its mean speed a little
below the nominal one; its duration is ``(length of the path with the first turn counted
at its outer radius) / speed``.

**Fraction.** ``fraction`` is the share of the grid's pixels that the path visits: the
distinct pixels (nearest pixel) of the reference sampled at ``Ts_s`` at the requested
speed. Each path's density parameter is solved for it to within 1 % (relative); a
fraction that the kind cannot reach is refused with the reachable range in the message
(the spiral and the rosette cover the inscribed disc only; no path may be longer than
:data:`MAX_LENGTH_RASTERS` raster traces).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._path_geometry import BUILDERS, MAX_LENGTH_RASTERS, Field, timing_length
from .grid import GridGeometry
from .._shared.errors import InputError, ResourceLimitError
from .._shared.validate import check_fraction, check_positive, check_shape
from .._shared.validate import check_choice

__all__ = ["CONTINUOUS_PATTERNS", "PathPlan", "plan_path", "path_positions", "visited_mask",
           "DEFAULT_TS_S", "MAX_LENGTH_RASTERS", "MAX_PATH_SAMPLES", "FRACTION_RTOL"]

CONTINUOUS_PATTERNS = ("spiral", "square-spiral", "lissajous", "rosette", "cycloid", "zigzag", "rotated-lines")

#: Sample period of the reference when none is given (the NPXY100A's 25 kHz).
DEFAULT_TS_S = 40e-6
#: Most reference samples in one path (16 M samples = 640 s at 25 kHz, 256 MiB of positions).
MAX_PATH_SAMPLES = 16_000_000
#: Relative tolerance on the fraction a path meets.
FRACTION_RTOL = 0.01
#: The solver stops once the fraction is this close (relative), well inside the tolerance.
_SOLVE_RTOL = 0.002


@dataclass(frozen=True)
class PathPlan(GridGeometry):
    """A continuous scan path over an image grid, sampled at the control rate.

    Attributes
    ----------
    shape : (int, int)
        ``(rows, cols)``.
    size_m : (float, float)
        Physical ``(width, height)`` of the image, metres.
    pattern : str
    fraction_target : float
    positions_m : ndarray (n, 2)
        Reference ``(x, y)`` in metres at every sample ``k Ts_s``.
    Ts_s : float
    mask : ndarray of bool
        Pixels the reference visits (nearest pixel of each sample).
    speed_m_per_s : float
        Nominal tip speed (mean speed; the spiral's constant linear velocity).
    parameters : dict
        The pattern's parameters in SI units (the solved density parameter included).
    seed : int
        Recorded for the run; every continuous path here is deterministic.
    """

    shape: tuple
    size_m: tuple
    pattern: str
    fraction_target: float
    positions_m: np.ndarray = field(repr=False)
    Ts_s: float
    mask: np.ndarray = field(repr=False)
    speed_m_per_s: float
    parameters: dict
    seed: int = 0

    # -- the ScanPlan-like interface (what the scan, the report and the recording read) --
    ordering = "path"
    continuous = True

    @property
    def segments(self):
        """No targets: an empty ``(0, 3)`` array (a path is one continuous trace)."""
        return np.zeros((0, 3), np.int64)

    @property
    def n_targets(self):
        return 0

    @property
    def n_samples(self):
        return len(self.positions_m)

    @property
    def fraction(self):
        """Fraction of the grid's pixels the path visits."""
        return float(self.mask.mean())

    @property
    def duration_s(self):
        return (self.n_samples - 1) * self.Ts_s

    @property
    def length_m(self):
        return float(np.sum(np.hypot(*np.diff(self.positions_m, axis=0).T)))

    @property
    def travel_m(self):
        """The path's length (the ScanPlan field of the same name is the travel between targets)."""
        return self.length_m

    @property
    def start_m(self):
        return self.positions_m[0]

    @property
    def end_m(self):
        return self.positions_m[-1]

    @property
    def peak_axis_speed_m_per_s(self):
        """Largest ``|dx/dt|`` and ``|dy/dt|`` of the reference, per axis (sample to sample)."""
        if self.n_samples < 2:
            return np.zeros(2)
        return np.abs(np.diff(self.positions_m, axis=0)).max(axis=0) / self.Ts_s

    @property
    def peak_speed_m_per_s(self):
        if self.n_samples < 2:
            return 0.0
        return float(np.hypot(*np.diff(self.positions_m, axis=0).T).max() / self.Ts_s)

    def summary(self):
        """JSON-ready facts of the plan."""
        return {
            "pattern": self.pattern, "kind": "continuous path", "shape": list(self.shape),
            "size_m": list(self.size_m), "pixel_size_m": list(self.pixel_size_m),
            "fraction_target": self.fraction_target, "fraction": self.fraction, "n_targets": 0,
            "n_pixels": int(self.mask.sum()), "n_samples": self.n_samples, "Ts_s": self.Ts_s,
            "duration_s": self.duration_s, "length_m": self.length_m, "speed_m_per_s": self.speed_m_per_s,
            "mean_speed_m_per_s": self.length_m / max(self.duration_s, self.Ts_s),
            "peak_speed_m_per_s": self.peak_speed_m_per_s,
            "peak_axis_speed_m_per_s": self.peak_axis_speed_m_per_s.tolist(),
            "line_rate_equivalent_Hz": self.speed_m_per_s / (2.0 * self.size_m[0]),
            "start_m": self.start_m.tolist(), "parameters": dict(self.parameters),
            "ordering": self.ordering, "travel_m": self.length_m, "seed": self.seed,
        }


# ----------------------------------------------------------------------------------------
# sampling: positions at the control rate along a path's pieces (:mod:`._path_geometry`)

def _sample(pieces, speed, Ts):
    """Positions at ``k Ts`` with every piece run at ``speed`` (mean) in turn."""
    durations = np.array([p.timing_length / speed for p in pieces])
    T = float(durations.sum())
    n = int(np.ceil(T / Ts - 1e-9)) + 1
    if n > MAX_PATH_SAMPLES:
        raise ResourceLimitError(
            f"the path would take {n} samples ({T:.0f} s at {1 / Ts:.0f} Hz), over the limit of "
            f"{MAX_PATH_SAMPLES} ({MAX_PATH_SAMPLES * Ts:.0f} s): raise the speed (--line-rate) or lower the fraction")
    n = max(n, 2)
    t = np.linspace(0.0, T, n)                # steps of T / (n - 1) <= Ts: the speed is met to one sample
    edges = np.concatenate([[0.0], np.cumsum(durations)])
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(pieces) - 1)
    out = np.empty((n, 2))
    for i, p in enumerate(pieces):
        sel = idx == i
        if np.any(sel):
            d = durations[i]
            u = np.clip((t[sel] - edges[i]) / d, 0.0, 1.0) if d > 0 else np.zeros(int(sel.sum()))
            out[sel] = p.fn(u)
    return out


def visited_mask(positions_m, shape, size_m):
    """Pixels (nearest) that a sequence of positions visits.

    Parameters
    ----------
    positions_m : ndarray (n, 2)
        ``(x, y)`` in metres from pixel (0, 0).
    shape : (int, int)
    size_m : (float, float)
        ``(width, height)`` of the image.

    Returns
    -------
    ndarray of bool, shape ``shape``
    """
    h, w = shape
    dx, dy = size_m[0] / w, size_m[1] / h
    p = np.asarray(positions_m, float)
    r = np.clip(np.rint(p[:, 1] / dy).astype(np.int64), 0, h - 1)
    c = np.clip(np.rint(p[:, 0] / dx).astype(np.int64), 0, w - 1)
    return (np.bincount(r * w + c, minlength=h * w) > 0).reshape(h, w)


# ----------------------------------------------------------------------------------------

def path_positions(pattern, shape, size_m, density, speed_m_per_s=None, frame_time_s=None, Ts_s=DEFAULT_TS_S,
                   **params):
    """Reference positions of a path at a given density parameter (no fraction solving).

    ``density`` is ``1 / pitch`` (spiral, square-spiral), ``n`` (lissajous, rosette),
    ``1 / advance`` (cycloid) or ``1 / spacing`` (zigzag, rotated-lines), in SI units.

    Returns
    -------
    positions_m : ndarray (n, 2)
    speed_m_per_s : float
    """
    f = Field(shape, size_m)
    build, _, _, _, _ = _make(pattern, f, params)
    pieces = build(_density_to_param(pattern, density))
    v = _speed(pieces, speed_m_per_s, frame_time_s)
    return _sample(pieces, v, Ts_s), v


def _density_to_param(pattern, density):
    return density if pattern in ("lissajous", "rosette") else 1.0 / density


def _make(pattern, f, params):
    check_choice("path pattern", pattern, CONTINUOUS_PATTERNS)
    return BUILDERS[pattern](f, params)


def _speed(pieces, speed_m_per_s, frame_time_s):
    if frame_time_s is not None:
        return timing_length(pieces) / frame_time_s
    return speed_m_per_s


def plan_path(shape, size_m, pattern, fraction=0.1, speed_m_per_s=None, frame_time_s=None, Ts_s=DEFAULT_TS_S,
              seed=0, **params):
    """Plan a continuous path that visits ``fraction`` of the grid's pixels.

    Parameters
    ----------
    shape : (int, int)
        Pixel grid ``(rows, cols)``.
    size_m : float or (float, float)
        Physical width (and height) of the image in metres; a single value is square.
    pattern : str
        One of :data:`CONTINUOUS_PATTERNS`.
    fraction : float
        Share of the grid's pixels the path visits, in (0, 1].
    speed_m_per_s : float, optional
        Mean tip speed (give this or ``frame_time_s``). A raster at line rate ``f`` over a
        width ``W`` has the tip speed ``2 W f``.
    frame_time_s : float, optional
        Duration of the path instead of a speed.
    Ts_s : float
        Sample period of the reference.
    seed : int
        Recorded (the paths are deterministic).
    **params
        ``bands`` (cycloid, default 4), ``angle_rad`` (rotated-lines, default 30 degrees).

    Returns
    -------
    PathPlan

    Raises
    ------
    InputError
        Unknown pattern, bad shape or size, a fraction outside what the kind can reach
        (the message gives the range), or a path over the sample budget
        (:class:`~afmscan._shared.errors.ResourceLimitError`).

    References
    ----------
    .. [1] I. A. Mahmood and S. O. R. Moheimani, "Spiral-scan atomic force microscopy: a
       constant linear velocity approach", IEEE NANO, 2010.
    .. [2] A. Bazaei, Y. K. Yong and S. O. R. Moheimani, "Combining spiral scanning and
       internal model control for sequential AFM imaging at video rate", IEEE/ASME Trans.
       Mechatronics 22(1), 2017.
    .. [3] T. Tuma, J. Lygeros, V. Kartik, A. Sebastian and A. Pantazi, "High-speed
       multiresolution scanning probe microscopy based on Lissajous scan trajectories",
       Nanotechnology 23, 185501, 2012.
    .. [4] N. Nikooienejad, M. Maroufi and S. O. R. Moheimani, "Rosette-scan video-rate
       atomic force microscopy: trajectory patterning and control design", Rev. Sci.
       Instrum. 90, 073702, 2019.
    .. [5] C. S. Oxvig, T. Arildsen and T. Larsen, "Magni: a Python package for compressive
       sampling and reconstruction of atomic force microscopy images", J. Open Research
       Software 2(1), 2014 (square spiral, zigzag, rotated lines).
    """
    h, w = check_shape(shape)
    if np.isscalar(size_m):
        size_m = (float(size_m), float(size_m) * h / w)
    size_m = tuple(float(s) for s in size_m)
    if len(size_m) != 2 or not all(np.isfinite(s) and s > 0 for s in size_m):
        raise InputError(f"the image size must be positive lengths, got {size_m!r}")
    frac = check_fraction(fraction, "--fraction")
    Ts = check_positive(Ts_s, "Ts_s", "s")
    if (speed_m_per_s is None) == (frame_time_s is None):
        raise InputError("give the path's speed (--line-rate) or its duration (--frame-time), not both")
    if speed_m_per_s is not None:
        check_positive(speed_m_per_s, "the path speed", "m/s")
    else:
        check_positive(frame_time_s, "--frame-time", "s")
    f = Field((h, w), size_m)
    build, (d_lo, d_hi), pname, to_param, note = _make(pattern, f, params)

    last_v = [0.0]

    def evaluate(d, coarse):
        pieces = build(to_param(d))
        v = _speed(pieces, speed_m_per_s, frame_time_s)
        last_v[0] = v
        # while searching, positions closer than 1/8 px add no pixel: sample at most that finely
        step = Ts * max(1, int((f.px / 8) / (v * Ts))) if coarse else Ts
        pos = _sample(pieces, v, step)
        mask = visited_mask(pos, (h, w), size_m)
        return mask.mean(), (pos, mask, v)

    grid = f"{h}x{w}"
    why = f" ({note})" if note else ""

    def out_of_reach(at_densest, f_end):
        if at_densest:
            gap = last_v[0] * Ts / f.px
            cap = "" if note else f" with a path of at most {MAX_LENGTH_RASTERS:g} raster lengths"
            if gap > 0.5:
                cap = f" at this speed, whose samples are {gap:.3g} px apart"
            return InputError(f"--fraction {frac:g} is out of reach for a {pattern} on {grid}: it visits at most "
                              f"{f_end:.4f} of the pixels{why}{cap}")
        return InputError(f"--fraction {frac:g} is out of reach for a {pattern} on {grid}: even its sparsest "
                          f"path visits {f_end:.4f} of the pixels")

    d0 = float(np.exp(np.log(d_lo) + 0.25 * (np.log(d_hi) - np.log(d_lo))))
    d_c, _ = _solve(lambda d: evaluate(d, True), d_lo, d_hi, frac, d0, _SOLVE_RTOL, out_of_reach)
    d, (fr, (pos, mask, v)) = _solve(lambda d: evaluate(d, False), d_lo, d_hi, frac, d_c, _SOLVE_RTOL,
                                     out_of_reach, max_iter=12)
    if abs(fr / frac - 1) > FRACTION_RTOL:
        # the count has a step here: look along a fine ladder of densities near the best one
        for dd in d * np.linspace(0.96, 1.04, 33):
            if d_lo <= dd <= d_hi:
                fr2, pay = evaluate(dd, False)
                if abs(fr2 / frac - 1) < abs(fr / frac - 1):
                    d, fr, (pos, mask, v) = dd, fr2, pay
                if abs(fr / frac - 1) <= _SOLVE_RTOL:
                    break
    if abs(fr / frac - 1) > FRACTION_RTOL:
        raise InputError(f"--fraction {frac:g}: a {pattern} on {grid} gets no closer than {fr:.4f} "
                         f"(the visited-pixel count jumps there); try a nearby fraction")
    prm = dict(params)
    prm[pname] = float(to_param(d))
    if pattern == "cycloid":
        prm.setdefault("bands", 4)
    if pattern == "rotated-lines":
        prm.setdefault("angle_rad", float(np.deg2rad(30.0)))
    return PathPlan((h, w), size_m, pattern, frac, pos, Ts, mask, float(v), prm, int(seed))


def _solve(evaluate, d_lo, d_hi, target, d0, rtol, out_of_reach, max_iter=60):
    """Density ``d`` in ``[d_lo, d_hi]`` whose fraction is ``target`` within ``rtol`` (relative).

    The fraction grows with the density, close to a power law: secant steps on ``log f``
    against ``log d`` from ``d0`` until the target is bracketed, then regula falsi
    (Illinois) inside the bracket, so the discrete pixel count, which is not quite
    monotone, cannot throw the search out. The ends of the range are evaluated only when a
    step reaches them (the densest path is the longest).

    Returns
    -------
    d : float
    (f, payload) : what ``evaluate(d)`` returned for the best ``d`` found.
    """
    xl, xh = np.log(d_lo), np.log(d_hi)
    lt = np.log(target)
    seen = []

    def ev(x):
        f, payload = evaluate(float(np.exp(x)))
        seen.append((abs(f / target - 1), float(np.exp(x)), (f, payload)))
        return np.log(f) - lt if f > 0 else -np.inf

    x = float(np.clip(np.log(d0), xl, xh))
    g = ev(x)
    below = (x, g) if g < 0 else None          # f < target
    above = (x, g) if g >= 0 else None
    prev = None
    side = 0
    for _ in range(max_iter):
        if min(s[0] for s in seen) <= rtol:
            break
        if below is not None and above is not None:
            (a, ga), (b, gb) = below, above
            if b - a == 0 or abs(b - a) < 1e-12:
                break
            xn = a - ga * (b - a) / (gb - ga) if np.isfinite(ga) and gb != ga else 0.5 * (a + b)
            if not (min(a, b) < xn < max(a, b)):
                xn = 0.5 * (a + b)
            gn = ev(xn)
            if gn >= 0:
                above = (xn, gn)
                if side == 1:
                    below = (a, ga * 0.5)
                side = 1
            else:
                below = (xn, gn)
                if side == -1:
                    above = (b, gb * 0.5)
                side = -1
            continue
        # not bracketed yet: a secant step (slope from the last two points, 1 at first)
        slope = 1.0
        if prev is not None and np.isfinite(prev[1]) and np.isfinite(g) and x != prev[0]:
            slope = float(np.clip((g - prev[1]) / (x - prev[0]), 0.25, 4.0))
        step = -g / slope if np.isfinite(g) else 2.0
        xn = float(np.clip(x + 1.1 * step, xl, xh))
        if xn == x:                                 # stuck at an end of the range
            if min(s[0] for s in seen) <= FRACTION_RTOL:
                break
            raise out_of_reach(x >= xh, float(np.exp(g + lt)) if np.isfinite(g) else 0.0)
        prev = (x, g)
        x, g = xn, ev(xn)
        if g >= 0:
            above = (x, g)
        else:
            below = (x, g)
    best = min(seen, key=lambda s: s[0])
    return best[1], best[2]
