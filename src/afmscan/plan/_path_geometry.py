"""The geometry of each continuous path pattern, as pieces the planner times and samples.

A path is a list of :class:`Piece`: a function of ``u`` in [0, 1] (linear in time) and its
"timing length" (speed x duration). :data:`BUILDERS` maps each pattern of
:data:`afmscan.plan.paths.CONTINUOUS_PATTERNS` to a function of the :class:`Field` and the
pattern's parameters that returns ``(build, density range, parameter name, parameter from
density, note on the reachable range)``; ``build(parameter)`` gives the pieces. The patterns'
definitions are in :mod:`afmscan.plan.paths` and docs/patterns.md; the fraction solve, the time
law's sampling and the checks are there too.
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from .._shared.validate import check_int

__all__ = ["Piece", "polyline", "curve", "timing_length", "Field", "clip_line", "BUILDERS", "MAX_LENGTH_RASTERS"]

#: Longest path, in raster traces (rows x field width): bounds the time and memory of a plan.
MAX_LENGTH_RASTERS = 4.0
#: Points per piece when the length of a smooth curve is integrated.
_LENGTH_POINTS = 1 << 17


class Piece:
    __slots__ = ("fn", "timing_length")

    def __init__(self, fn, timing_length):
        self.fn = fn
        self.timing_length = float(timing_length)


def polyline(vertices):
    """A piece at constant speed along straight legs."""
    v = np.asarray(vertices, float)
    seg = np.hypot(*np.diff(v, axis=0).T)
    keep = np.concatenate([[True], seg > 0])
    v = v[keep]
    c = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(v, axis=0).T))])
    L = c[-1]

    def fn(u):
        s = np.asarray(u) * L
        return np.column_stack([np.interp(s, c, v[:, 0]), np.interp(s, c, v[:, 1])])
    return Piece(fn, L)


def curve(fn, cycles=1.0):
    """A smooth piece traversed with its own time law ``u``; its length is integrated on 256
    points per cycle of its fastest tone (``cycles`` over the piece), at least 4096: the
    polyline length of a sinusoid is then within 1e-4 of the arc length."""
    p = fn(np.linspace(0.0, 1.0, int(min(_LENGTH_POINTS * 8, max(4096, 256 * cycles)))))
    return Piece(fn, float(np.sum(np.hypot(*np.diff(p, axis=0).T))))


def timing_length(pieces):
    return float(sum(p.timing_length for p in pieces))




# ----------------------------------------------------------------------------------------
# the patterns: each returns (builder(density) -> pieces, density range, parameter name,
# parameter from density, note on the reachable range)

class Field:
    def __init__(self, shape, size_m):
        self.h, self.w = shape
        self.dx, self.dy = size_m[0] / self.w, size_m[1] / self.h
        self.W, self.H = (self.w - 1) * self.dx, (self.h - 1) * self.dy
        self.cx, self.cy = self.W / 2.0, self.H / 2.0
        self.px = min(self.dx, self.dy)
        self.max_length = MAX_LENGTH_RASTERS * self.h * self.W


def _spiral(f: Field, params):
    R = min(f.W, f.H) / 2.0

    def build(pitch):
        b = pitch / (2 * np.pi)
        th_max = R / b
        th = np.linspace(0.0, th_max, max(4096, int(th_max / 2e-3)))
        ds = np.sqrt((b * th) ** 2 + b * b)                     # ds / dtheta
        ds_core = np.sqrt(pitch ** 2 + b * b)                    # at the end of the first turn
        vdt = np.maximum(ds, ds_core)                           # speed x dt / dtheta
        tau = np.concatenate([[0.0], np.cumsum(0.5 * (vdt[1:] + vdt[:-1]) * np.diff(th))])

        def fn(u):
            t = np.interp(np.asarray(u) * tau[-1], tau, th)
            r = b * t
            return np.column_stack([f.cx + r * np.cos(t), f.cy + r * np.sin(t)])
        return [Piece(fn, tau[-1])]
    lo = 0.5 * f.px
    hi = R
    return build, (1.0 / hi, 1.0 / lo), "pitch_m", lambda d: 1.0 / d, (
        "the spiral covers the disc inscribed in the field")


def _square_spiral(f: Field, params):
    def build(pitch):
        # built from the outside in (corner (0, 0) round the edge, each ring one pitch further
        # in, until a leg would have no length left), then reversed so the scan starts near the
        # centre: the innermost leg shrinks to nothing continuously as the pitch changes, so the
        # visited-pixel count is continuous in the pitch (an outward spiral clipped at the edge
        # gains or loses a whole edge leg at once)
        verts = [(0.0, 0.0)]
        x, y = 0.0, 0.0
        dirs = ((1, 0), (0, 1), (-1, 0), (0, -1))
        i = 0
        while len(verts) < 1_000_000:
            ux, uy = dirs[i % 4]
            j = i // 2
            # x legs: W, W, W - p, W - 2p, ...; y legs: H, H - p, H - 2p, ...
            L = f.W - max(0, j - 1) * pitch if ux else f.H - j * pitch
            if L <= 0:
                break
            x, y = x + ux * L, y + uy * L
            verts.append((x, y))
            i += 1
        return [polyline(verts[::-1])]
    return build, (2.0 / min(f.W, f.H), 1.0 / (0.5 * f.px)), "pitch_m", lambda d: 1.0 / d, ""


def _lissajous(f: Field, params):
    def build(n):
        def fn(u):
            u = np.asarray(u)
            return np.column_stack([f.cx + f.cx * np.sin(2 * np.pi * n * u),
                                    f.cy + f.cy * np.sin(2 * np.pi * (n - 1) * u)])
        return [curve(fn, n)]
    per_n = build(8.0)[0].timing_length / 8.0
    return build, (2.0, max(3.0, f.max_length / per_n)), "n", lambda d: d, ""


def _rosette(f: Field, params):
    R = min(f.W, f.H) / 2.0

    def build(n):
        def fn(u):
            a = 2 * np.pi * n * np.asarray(u)
            b = 2 * np.pi * (n - 1) * np.asarray(u)
            return np.column_stack([f.cx + R / 2 * (np.cos(a) + np.cos(b)),
                                    f.cy + R / 2 * (np.sin(a) - np.sin(b))])
        return [curve(fn, n)]
    per_n = build(8.0)[0].timing_length / 8.0
    return build, (2.0, max(3.0, f.max_length / per_n)), "n", lambda d: d, (
        "the rosette covers the disc inscribed in the field")


def _cycloid(f: Field, params):
    bands = check_int(params.get("bands", 4), "cycloid bands", minimum=1, maximum=max(1, f.h // 4))
    rho = f.H / (2 * bands)
    if 2 * rho >= f.W:
        raise InputError(f"cycloid: {bands} band(s) of loops {2 * rho * 1e6:.3g} um high do not fit in a "
                         f"{f.W * 1e6:.3g} um wide field; use more bands")
    span = f.W - 2 * rho

    def build(adv):
        pieces = []
        phi_end = 2 * np.pi * span / adv
        prev_end = None
        for k in range(bands):
            yb = rho + 2 * rho * k
            sgn = 1.0 if k % 2 == 0 else -1.0
            x0 = rho if sgn > 0 else f.W - rho

            def fn(u, yb=yb, sgn=sgn, x0=x0):
                ph = np.asarray(u) * phi_end
                xc = x0 + sgn * adv * ph / (2 * np.pi)
                return np.column_stack([xc + sgn * rho * np.sin(ph), yb - rho * np.cos(ph)])
            start = fn(np.array([0.0]))[0]
            if prev_end is not None:
                pieces.append(polyline([prev_end, start]))
            pieces.append(curve(fn, phi_end / (2 * np.pi)))
            prev_end = fn(np.array([1.0]))[0]
        return pieces
    adv_min = np.pi * f.W * f.H / f.max_length
    return build, (1.0 / span, 1.0 / adv_min), "advance_m", lambda d: 1.0 / d, ""


def _zigzag(f: Field, params):
    def build(delta):
        n = int(np.ceil(f.H / delta - 1e-9))
        ys = np.minimum(np.arange(n + 1) * delta, f.H)
        xs = np.where(np.arange(n + 1) % 2 == 0, 0.0, f.W)
        if ys[-1] - ys[-2] < delta:                      # last pass shortened at the bottom edge
            frac = (ys[-1] - ys[-2]) / delta
            xs[-1] = xs[-2] + (xs[-1] - xs[-2]) * frac
        return [polyline(np.column_stack([xs, ys]))]
    dmin = max(0.5 * f.px, f.h * f.W / f.max_length * f.dy)
    return build, (1.0 / f.H, 1.0 / dmin), "spacing_m", lambda d: 1.0 / d, ""


def clip_line(p0, d, W, H):
    """Segment of the line ``p0 + t d`` inside ``[0, W] x [0, H]`` (Liang-Barsky), or None."""
    t0, t1 = -np.inf, np.inf
    for pc, dc, hi in ((p0[0], d[0], W), (p0[1], d[1], H)):
        if abs(dc) < 1e-15:
            if pc < 0 or pc > hi:
                return None
            continue
        a, b = (0 - pc) / dc, (hi - pc) / dc
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    if t1 <= t0:
        return None
    return p0 + t0 * d, p0 + t1 * d


def _rotated_lines(f: Field, params):
    angle = float(params.get("angle_rad", np.deg2rad(30.0)))
    if not (np.isfinite(angle) and -np.pi / 2 < angle < np.pi / 2):
        raise InputError(f"rotated-lines: the angle must be within (-90, 90) degrees, got {np.rad2deg(angle):g}")
    d = np.array([np.cos(angle), np.sin(angle)])
    nrm = np.array([-d[1], d[0]])
    corners = np.array([[0, 0], [f.W, 0], [0, f.H], [f.W, f.H]], float)
    proj = corners @ nrm
    c_lo, c_hi = proj.min(), proj.max()

    first = corners[np.argmin(proj)]
    last = corners[np.argmax(proj)]

    def build(s):
        offs = np.arange(c_lo + s / 2, c_hi, s)
        if len(offs) == 0:
            offs = np.array([(c_lo + c_hi) / 2])
        # from the corner where the lines start to the one where they end: a line (and the move
        # to it along the edge) that appears or vanishes there has no length, so the visited
        # pixels change continuously with the spacing
        verts = [first]
        fwd = True
        for c in offs:
            seg = clip_line(nrm * c, d, f.W, f.H)
            if seg is None:
                continue
            a, b = seg if fwd else seg[::-1]
            verts += [a, b]
            fwd = not fwd
        verts.append(last)
        return [polyline(verts)]
    smin = max(0.5 * f.px, (c_hi - c_lo) * max(f.W, f.H) / f.max_length)
    return build, (1.0 / (c_hi - c_lo), 1.0 / smin), "spacing_m", lambda d_: 1.0 / d_, ""


BUILDERS = {"spiral": _spiral, "square-spiral": _square_spiral, "lissajous": _lissajous, "rosette": _rosette,
             "cycloid": _cycloid, "zigzag": _zigzag, "rotated-lines": _rotated_lines}
