"""Synthetic AFM specimens (height maps in metres) like the calibration samples of AFM labs.

Every generator returns an :class:`afmscan.io.specimen.Specimen` and is deterministic for a
given ``seed`` (``numpy.random.default_rng(seed)``). Heights are sampled at the pixel centres
``x = (j + 1/2) dx``, ``y = (i + 1/2) dy`` (row 0 at the top); gratings are area-averaged over
each pixel (exact, so edges are anti-aliased rather than jagged).

``cs20ng_grating`` (kind ``"grating"``)
    A CS-20NG-like hole grating: the 2-D array of the BudgetSensors CS-20NG calibration standard
    (SiO2 features on Si, 500 nm pitch, 20 nm nominal step height), modelled as square holes of
    250 nm side (half the pitch), 20 nm deep, in a flat top surface at z = 0 (holes at -20 nm).
    ``pattern="pillars"`` inverts it; ``"chessboard"`` gives a chessboard of 250 nm squares.
    This is the sample of the paper's follow-up hardware imaging (5 um, 512 x 512).
``cs20ng_specimen`` (kind ``"cs20ng"``)
    The CS-20NG grating as the NPXY100A instrument measured it (issue 26, the calibration data's
    ``specimen_cs20ng_measured``): round holes of radius 127.5 nm, 20 nm deep with a 1.5 nm
    spread between holes, on a 503.5 nm lattice rotated by 3 deg and sheared by 15 mrad, in a
    flat top at 0. Walls are steep by default (the tip that turns them into ~31 nm ramps belongs
    to the instrument model); each pixel holds its area average. Default area 5 um.
``line_grating`` (kind ``"lines"``)
    1-D grating of ridges 20 nm high, 1 um pitch, 50 % duty, running along y (across the fast x
    scan axis, the harder case for the stage); ``orientation="horizontal"`` turns it.
``dna_strands`` (kind ``"dna"``)
    DNA-like strands on a flat substrate: 2-D worm-like chains (tangent angle a random walk with
    variance ``ds / persistence_length`` per step; persistence length 50 nm as for dsDNA),
    contour lengths log-normal around 400 nm, heights 2 nm, Gaussian cross-section 8 nm FWHM
    (the apparent width at the AFM's resolution; dsDNA itself is 2 nm wide). Crossings take the
    higher strand (no stacking). Default area 1 um.
``particles`` (kind ``"particles"``)
    Non-overlapping spherical caps (nanoparticles / islands) on a flat substrate: sphere radii
    log-normal around 40 nm, cap height a uniform 40-100 % of the radius. Default area 2 um.

Artefacts (off unless ``artefacts=True`` or an :class:`Artefacts`): in this order, tip
convolution by a parabolic tip of apex radius 10 nm (grey dilation of the surface by the tip
shape ``-(u^2 + v^2) / (2 R)``: what a tip of finite size records), a tilt of 1 mrad in x and
0.5 mrad in y, and per-row offsets of 0.2 nm rms (scan-line noise) plus 0.05 nm rms white noise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .._shared.errors import InputError
from .._shared.validate import check_choice, check_shape
from ..io.specimen import SAVE_EXTENSIONS, Specimen, physical_size, save_specimen
from .._shared.fileio import check_output
from ..io import writers   # by module: a replaced writer is seen here
import os
from scipy.ndimage import grey_dilation
from scipy.spatial import cKDTree

__all__ = ["Artefacts", "KINDS", "DEFAULT_SIZE_M", "make_specimen", "cs20ng_grating", "cs20ng_specimen",
           "line_grating",
           "dna_strands", "particles", "apply_artefacts", "tip_dilate"]


@dataclass(frozen=True)
class Artefacts:
    """Realistic AFM artefacts applied by :func:`apply_artefacts` (set a field to 0/None for off).

    tip_radius_m : apex radius of the parabolic tip (``None`` or 0: no tip convolution).
    tilt : ``(dz/dx, dz/dy)`` plane tilt, radians.
    row_noise_m : rms of the per-row (scan-line) offsets.
    white_noise_m : rms of the per-pixel noise.
    """

    tip_radius_m: float | None = 10e-9
    tilt: tuple = (1e-3, 0.5e-3)
    row_noise_m: float = 0.2e-9
    white_noise_m: float = 0.05e-9


#: default physical width per kind (metres)
DEFAULT_SIZE_M = {"grating": 5e-6, "cs20ng": 5e-6, "lines": 5e-6, "dna": 1e-6, "particles": 2e-6}


def _grid(shape, size_m):
    rows, cols = check_shape(shape, "specimen grid")
    xs, ys = physical_size(size_m, (rows, cols))
    return rows, cols, xs, ys


def _periodic_coverage(edges, pitch, start, width):
    """Fraction of each interval [edges[k], edges[k+1]] covered by [start, start+width) + n pitch."""
    def cum(x):  # measure of the covered set in [0, x]
        u = x - start
        n = np.floor(u / pitch)
        return n * width + np.clip(u - n * pitch, 0.0, width)
    c = cum(edges)
    return np.diff(c) / np.diff(edges)


def _finish(z, xs, ys, kind, params, seed, artefacts):
    meta = {"kind": kind, "params": params, "seed": seed, "synthetic": True}
    spec = Specimen(z, xs, ys, f"synthetic:{kind}", "Height", meta)
    if artefacts:
        art = Artefacts() if artefacts is True else artefacts
        spec = apply_artefacts(spec, art, seed)
    return spec


def cs20ng_grating(shape=(512, 512), size_m=5e-6, *, pitch_m=500e-9, feature_m=250e-9,
                   depth_m=20e-9, pattern="holes", seed=0, artefacts=False):
    """CS-20NG-like 2-D grating: square holes (or pillars, or a chessboard), heights in metres.

    The first feature starts half a land in from the left/top edge, so the pattern is centred on
    each cell. The top surface is at 0 and the hole floors at ``-depth_m`` (pillars: floor 0,
    tops ``+depth_m``).
    """
    if pattern not in ("holes", "pillars", "chessboard"):
        raise InputError(f"pattern must be 'holes', 'pillars' or 'chessboard', got {pattern!r}")
    if not (0 < feature_m < pitch_m):
        raise InputError(f"feature_m must be between 0 and pitch_m ({pitch_m!r}), got {feature_m!r}")
    rows, cols, xs, ys = _grid(shape, size_m)
    start = (pitch_m - feature_m) / 2
    cx = _periodic_coverage(np.linspace(0, xs, cols + 1), pitch_m, start, feature_m)
    cy = _periodic_coverage(np.linspace(0, ys, rows + 1), pitch_m, start, feature_m)
    if pattern == "chessboard":
        # cells of side pitch/2 alternate; coverage of a chessboard is a b + (1-a)(1-b)
        half = pitch_m / 2
        ax = _periodic_coverage(np.linspace(0, xs, cols + 1), pitch_m, 0.0, half)
        ay = _periodic_coverage(np.linspace(0, ys, rows + 1), pitch_m, 0.0, half)
        frac = np.outer(ay, ax) + np.outer(1 - ay, 1 - ax)
        z = -depth_m * frac + 0.0  # (+ 0.0: no negative zeros)
    else:
        frac = np.outer(cy, cx)
        z = (-depth_m * frac + 0.0) if pattern == "holes" else depth_m * frac
    params = {"pitch_m": pitch_m, "feature_m": feature_m, "depth_m": depth_m, "pattern": pattern}
    return _finish(z, xs, ys, "grating", params, seed, artefacts)


def _lattice(pitch_m, rotation_deg, shear_rad):
    """Lattice vectors (columns of a 2 x 2 matrix, (x, y) in metres): a square lattice of pitch
    ``pitch_m`` sheared by ``x += shear_rad * y`` and then rotated by ``rotation_deg``."""
    th = math.radians(rotation_deg)
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    return rot @ np.array([[1.0, shear_rad], [0.0, 1.0]]) * pitch_m


def _hole_depth_fraction(dist_m, radius_m, ramp_m):
    """Fraction of the hole depth at distance ``dist_m`` from its centre: 1 inside, 0 outside,
    a linear wall of horizontal width ``ramp_m`` centred on the radius."""
    return np.clip((radius_m - dist_m) / ramp_m + 0.5, 0.0, 1.0)


def cs20ng_specimen(shape=(512, 512), size_m=5e-6, *, seed=0, hole_radius_m=127.5e-9, depth_m=20e-9,
                    depth_spread_m=1.5e-9, pitch_m=503.5e-9, rotation_deg=3.0, shear_rad=0.015,
                    edge_ramp_m=0.0, flat_noise_m=0.0, origin_m=None, supersample=4, artefacts=False):
    """The CS-20NG grating as measured: round holes on a rotated, sheared lattice (metres).

    Holes sit at ``origin + m a1 + n a2`` (integers ``m, n``), where ``a1, a2`` are the columns
    of ``R(rotation) S(shear) * pitch`` (``S = [[1, shear], [0, 1]]``: the lattice's second axis
    leans by ``shear_rad``; rotation from +x towards +y, i.e. down the rows). Each hole has
    its own depth ``depth_m + N(0, depth_spread_m)`` (seeded); the top surface is at 0.

    Walls: the true grating has steep walls; the ~31 nm ramps of the measured images are tip
    convolution (a parabolic tip of radius R on a step of depth d shows a ramp of
    ``sqrt(2 R d)``: R = 24 nm, d = 20 nm gives 31 nm), which the instrument model applies, so
    ``edge_ramp_m`` defaults to 0 (a vertical wall). A positive ``edge_ramp_m`` gives a linear
    (conical) wall of that horizontal width, centred on the radius. Each pixel is the average
    of ``supersample**2`` points on a regular sub-grid, each with a wall at least one sub-pixel
    wide, so edges are anti-aliased at the pixel scale and the hole area is exact to well
    under a pixel.

    Parameters
    ----------
    shape : (int, int)
        Pixels, ``(rows, cols)``.
    size_m : float or (float, float)
        Width (height from the shape, square pixels) or ``(width, height)``, metres.
    seed : int
        Seeds the lattice origin (when ``origin_m`` is None), the hole depths and the noise.
    hole_radius_m : float
        Hole radius at mid-depth (measured: 125-130 nm).
    depth_m, depth_spread_m : float
        Mean hole depth and its standard deviation between holes (20 nm, 1.5 nm).
    pitch_m : float
        Lattice pitch (measured: 500-507 nm).
    rotation_deg : float
        Rotation of the lattice (measured: 1.3-5 deg).
    shear_rad : float
        Shear of the lattice (measured: 12-18 mrad).
    edge_ramp_m : float
        Horizontal width of the hole walls; 0 for steep walls.
    flat_noise_m : float
        Rms of white height noise added everywhere (0: none). The 0.32 nm scatter of the
        measured flat top includes the instrument's z noise, so the default leaves it out.
    origin_m : (float, float), optional
        ``(x, y)`` of the hole ``m = n = 0``; default a seeded uniform point in the first cell.
    supersample : int
        Sub-grid points per pixel side (1-16).
    artefacts : bool or Artefacts
        As for the other generators (module docstring).

    Returns
    -------
    Specimen
        Heights in metres; ``metadata["params"]`` holds every parameter, the lattice vectors
        ``lattice_m`` (``[a1, a2]`` as ``(x, y)``), the origin and the number of holes whose
        centre lies in the field.

    Examples
    --------
    >>> s = cs20ng_specimen((128, 128), 1.25e-6, seed=1)
    >>> bool(s.z_m.max() == 0.0 and -25e-9 < s.z_m.min() < -15e-9)
    True
    >>> s.metadata["kind"], s.metadata["params"]["pitch_m"]
    ('cs20ng', 5.035e-07)

    References
    ----------
    BudgetSensors CS-20NG calibration standard (500 nm pitch, 20 nm step); issue 26 and
    ``shared/data/instrument/npxy100a_cs20ng_2019.json`` (``specimen_cs20ng_measured``).
    """
    if not (0 < hole_radius_m < pitch_m / 2):
        raise InputError(f"hole_radius_m must be between 0 and pitch_m / 2 ({pitch_m / 2!r}), got {hole_radius_m!r}")
    if not (depth_m > 0 and depth_spread_m >= 0 and edge_ramp_m >= 0 and flat_noise_m >= 0):
        raise InputError("depth_m must be positive and depth_spread_m, edge_ramp_m, flat_noise_m non-negative")
    if int(supersample) != supersample or not 1 <= supersample <= 16:
        raise InputError(f"supersample must be an integer 1-16, got {supersample!r}")
    rows, cols, xs, ys = _grid(shape, size_m)
    rng = np.random.default_rng(seed)
    lat = _lattice(pitch_m, rotation_deg, shear_rad)
    origin = lat @ rng.uniform(0, 1, 2) if origin_m is None else np.asarray(origin_m, dtype=float)
    inv = np.linalg.inv(lat)
    corners = inv @ (np.array([[0, xs, 0, xs], [0, 0, ys, ys]]) - origin[:, None])
    lo = np.floor(corners.min(axis=1)).astype(int) - 1
    hi = np.ceil(corners.max(axis=1)).astype(int) + 1
    depths = depth_m + depth_spread_m * rng.standard_normal((hi - lo + 1)[::-1])  # [n, m]
    dy, dx = ys / rows, xs / cols
    ramp = max(edge_ramp_m, min(dx, dy) / supersample)
    z = np.zeros((rows, cols))
    for fy in (np.arange(supersample) + 0.5) / supersample:
        y = (np.arange(rows)[:, None] + fy) * dy
        for fx in (np.arange(supersample) + 0.5) / supersample:
            x = (np.arange(cols)[None, :] + fx) * dx
            px, py = x - origin[0], y - origin[1]
            m = np.rint(inv[0, 0] * px + inv[0, 1] * py)
            n = np.rint(inv[1, 0] * px + inv[1, 1] * py)
            dist = np.hypot(px - lat[0, 0] * m - lat[0, 1] * n, py - lat[1, 0] * m - lat[1, 1] * n)
            d = depths[n.astype(int) - lo[1], m.astype(int) - lo[0]]
            z -= d * _hole_depth_fraction(dist, hole_radius_m, ramp)
    z /= supersample ** 2
    if flat_noise_m:
        z += rng.normal(0.0, flat_noise_m, z.shape)
    z += 0.0  # no negative zeros
    mm, nn = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
    cx, cy = (lat @ np.vstack([mm.ravel(), nn.ravel()])) + origin[:, None]
    n_holes = int(np.count_nonzero((cx >= 0) & (cx < xs) & (cy >= 0) & (cy < ys)))
    params = {"hole_radius_m": hole_radius_m, "depth_m": depth_m, "depth_spread_m": depth_spread_m,
              "pitch_m": pitch_m, "rotation_deg": rotation_deg, "shear_rad": shear_rad,
              "edge_ramp_m": edge_ramp_m, "flat_noise_m": flat_noise_m, "supersample": int(supersample),
              "origin_m": [float(v) for v in origin], "lattice_m": lat.T.tolist(), "n_holes": n_holes}
    return _finish(z, xs, ys, "cs20ng", params, seed, artefacts)


def line_grating(shape=(512, 512), size_m=5e-6, *, pitch_m=1e-6, duty=0.5, height_m=20e-9,
                 orientation="vertical", seed=0, artefacts=False):
    """1-D grating of rectangular ridges (``vertical``: ridges along y, profile along x)."""
    if orientation not in ("vertical", "horizontal"):
        raise InputError(f"orientation must be 'vertical' or 'horizontal', got {orientation!r}")
    if not (0 < duty < 1):
        raise InputError(f"duty must be between 0 and 1, got {duty!r}")
    rows, cols, xs, ys = _grid(shape, size_m)
    w = duty * pitch_m
    if orientation == "vertical":
        c = _periodic_coverage(np.linspace(0, xs, cols + 1), pitch_m, (pitch_m - w) / 2, w)
        z = np.broadcast_to(height_m * c, (rows, cols))
    else:
        c = _periodic_coverage(np.linspace(0, ys, rows + 1), pitch_m, (pitch_m - w) / 2, w)
        z = np.broadcast_to(height_m * c[:, None], (rows, cols))
    params = {"pitch_m": pitch_m, "duty": duty, "height_m": height_m, "orientation": orientation}
    return _finish(np.array(z), xs, ys, "lines", params, seed, artefacts)


def _wlc_path(rng, length_m, persistence_m, ds, xs, ys):
    n = max(2, int(math.ceil(length_m / ds)) + 1)
    theta = rng.uniform(0, 2 * np.pi) + np.concatenate(
        [[0.0], np.cumsum(rng.normal(0.0, math.sqrt(ds / persistence_m), n - 2))])
    start = rng.uniform([0.0, 0.0], [xs, ys])
    steps = ds * np.column_stack([np.cos(theta), np.sin(theta)])
    pts = start + np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
    return pts - pts.mean(axis=0) + start  # centre the chain on its random start point


def dna_strands(shape=(512, 512), size_m=1e-6, *, n_strands=None, length_m=400e-9, length_sigma=0.3,
                persistence_m=50e-9, height_m=2e-9, width_m=8e-9, seed=0, artefacts=False):
    """DNA-like worm-like chains on a flat substrate at 0 (heights in metres).

    ``n_strands`` defaults to 8 per square micrometre (at least 1); ``width_m`` is the FWHM of
    the Gaussian cross-section; contour lengths are log-normal (median ``length_m``, log sigma
    ``length_sigma``), clipped to 0.25 .. 4 times the median.
    """
    rows, cols, xs, ys = _grid(shape, size_m)
    rng = np.random.default_rng(seed)
    if n_strands is None:
        n_strands = max(1, int(round(8 * xs * ys / 1e-12)))
    dy, dx = ys / rows, xs / cols
    ds = min(width_m / 8, dx / 2, dy / 2)
    lengths = np.clip(length_m * np.exp(rng.normal(0, length_sigma, n_strands)), length_m / 4, 4 * length_m)
    paths = [_wlc_path(rng, L, persistence_m, ds, xs, ys) for L in lengths]
    pts = np.vstack(paths)
    sigma = width_m / (2 * math.sqrt(2 * math.log(2)))
    yy, xx = np.mgrid[0:rows, 0:cols]
    centres = np.column_stack([(xx.ravel() + 0.5) * dx, (yy.ravel() + 0.5) * dy])
    d, _ = cKDTree(pts).query(centres, distance_upper_bound=5 * sigma)
    z = np.where(np.isfinite(d), height_m * np.exp(-0.5 * (np.minimum(d, 1.0) / sigma) ** 2), 0.0)
    z = z.reshape(rows, cols)
    if z.max() <= 0:  # every strand fell off the field: put one in the middle
        return dna_strands(shape, size_m, n_strands=n_strands, length_m=length_m, length_sigma=length_sigma,
                           persistence_m=persistence_m, height_m=height_m, width_m=width_m,
                           seed=seed + 1, artefacts=artefacts)
    params = {"n_strands": n_strands, "length_m": length_m, "length_sigma": length_sigma,
              "persistence_m": persistence_m, "height_m": height_m, "width_m": width_m,
              "contour_lengths_m": [float(v) for v in lengths]}
    return _finish(z, xs, ys, "dna", params, seed, artefacts)


def particles(shape=(512, 512), size_m=2e-6, *, n_particles=None, radius_m=40e-9, radius_sigma=0.25,
              cap_fraction=(0.4, 1.0), seed=0, artefacts=False):
    """Non-overlapping spherical caps on a flat substrate at 0 (heights in metres).

    Sphere radii are log-normal (median ``radius_m``, log sigma ``radius_sigma``); each cap is
    ``h = f R`` high with ``f`` uniform in ``cap_fraction``, base radius ``sqrt(2 R h - h^2)``.
    ``n_particles`` defaults to 10 per square micrometre; placements overlapping earlier caps
    are redrawn (up to 50 tries each, then skipped).
    """
    rows, cols, xs, ys = _grid(shape, size_m)
    rng = np.random.default_rng(seed)
    if n_particles is None:
        n_particles = max(1, int(round(10 * xs * ys / 1e-12)))
    dy, dx = ys / rows, xs / cols
    z = np.zeros((rows, cols))
    placed = []  # (x, y, base radius)
    caps = []
    for _ in range(n_particles):
        R = radius_m * math.exp(rng.normal(0, radius_sigma))
        h = R * rng.uniform(*cap_fraction)
        a = math.sqrt(max(2 * R * h - h * h, 0.0))
        for _try in range(50):
            x0, y0 = rng.uniform(0, xs), rng.uniform(0, ys)
            if all((x0 - px) ** 2 + (y0 - py) ** 2 > (a + pa) ** 2 for px, py, pa in placed):
                break
        else:
            continue
        placed.append((x0, y0, a))
        caps.append({"x_m": x0, "y_m": y0, "radius_m": R, "height_m": h})
        j0, j1 = max(0, int((x0 - a) / dx) - 1), min(cols, int((x0 + a) / dx) + 2)
        i0, i1 = max(0, int((y0 - a) / dy) - 1), min(rows, int((y0 + a) / dy) + 2)
        if j1 <= j0 or i1 <= i0:
            continue
        X = (np.arange(j0, j1) + 0.5) * dx - x0
        Y = (np.arange(i0, i1) + 0.5) * dy - y0
        r2 = Y[:, None] ** 2 + X[None, :] ** 2
        cap = np.where(r2 < a * a, np.sqrt(np.maximum(R * R - r2, 0.0)) - (R - h), 0.0)
        np.maximum(z[i0:i1, j0:j1], cap, out=z[i0:i1, j0:j1])
    if z.max() <= 0:
        z[rows // 2, cols // 2] = radius_m * 0.5  # pathological tiny grid: keep a feature
    params = {"n_particles": n_particles, "radius_m": radius_m, "radius_sigma": radius_sigma,
              "cap_fraction": list(cap_fraction), "n_placed": len(caps)}
    return _finish(z, xs, ys, "particles", params, seed, artefacts)


def tip_dilate(z, pixel_size_m, tip_radius_m, max_half_width_px=50):
    """Image ``z`` with a parabolic tip of apex radius ``tip_radius_m`` (grey dilation).

    The recorded height at p is ``max_q z(p + q) - |q|^2 / (2 R)``: the apex height of the tip
    resting on the surface. The footprint extends to where the tip is deeper than the surface's
    whole height range, ``|q| <= sqrt(2 R (max - min))``, capped at ``max_half_width_px``.
    """
    dy, dx = (pixel_size_m, pixel_size_m) if np.ndim(pixel_size_m) == 0 else pixel_size_m
    ptp = float(np.ptp(z))
    reach = math.sqrt(2 * tip_radius_m * max(ptp, 1e-15))
    ky = min(max_half_width_px, int(math.ceil(reach / dy)))
    kx = min(max_half_width_px, int(math.ceil(reach / dx)))
    if kx == 0 and ky == 0:
        return np.array(z, dtype=float)
    v = np.arange(-ky, ky + 1)[:, None] * dy
    u = np.arange(-kx, kx + 1)[None, :] * dx
    tip = -(u ** 2 + v ** 2) / (2 * tip_radius_m)
    return grey_dilation(np.asarray(z, dtype=float), structure=tip, mode="nearest")


def apply_artefacts(spec, artefacts=None, seed=0):
    """``spec`` with tip convolution, tilt and scan-line/white noise (see :class:`Artefacts`)."""
    art = artefacts or Artefacts()
    rng = np.random.default_rng([seed, 7919])  # independent of the geometry's stream
    z = np.array(spec.z_m)
    rows, cols = z.shape
    dy, dx = spec.pixel_size_m
    if art.tip_radius_m:
        z = tip_dilate(z, (dy, dx), art.tip_radius_m)
    tx, ty = art.tilt
    if tx or ty:
        x = (np.arange(cols) + 0.5) * dx - spec.x_size_m / 2
        y = (np.arange(rows) + 0.5) * dy - spec.y_size_m / 2
        z = z + tx * x[None, :] + ty * y[:, None]
    if art.row_noise_m:
        z = z + rng.normal(0, art.row_noise_m, (rows, 1))
    if art.white_noise_m:
        z = z + rng.normal(0, art.white_noise_m, (rows, cols))
    meta = dict(spec.metadata)
    meta["artefacts"] = asdict(art)
    return Specimen(z, spec.x_size_m, spec.y_size_m, spec.source, spec.channel, meta)


#: kind name -> generator
KINDS = {"grating": cs20ng_grating, "cs20ng": cs20ng_specimen, "lines": line_grating, "dna": dna_strands, "particles": particles}


def make_specimen(kind, shape=(512, 512), size_m=None, seed=0, artefacts=False, **params):
    """Generate a synthetic specimen of ``kind`` (``grating``, ``cs20ng``, ``lines``, ``dna``, ``particles``).

    ``size_m`` defaults to :data:`DEFAULT_SIZE_M` of the kind (width; height from the shape,
    square pixels); ``params`` go to the generator.
    """
    check_choice("specimen kind", kind, KINDS)
    return KINDS[kind](shape, DEFAULT_SIZE_M[kind] if size_m is None else size_m, seed=seed,
                       artefacts=artefacts, **params)


def write_sample(kind, out, shape=(512, 512), size_m=None, seed=0, artefacts=False, preview=None, force=False):
    """``afmscan sample``: generate a synthetic specimen and write it (and a preview figure).

    Parameters
    ----------
    kind : {"grating", "cs20ng", "lines", "dna", "particles"}
    out : str
        ``.png`` (16-bit heights with Gwyddion keys), ``.npy`` (metres, no size), ``.gwy``, ``.gsf``.
    preview : str, optional
        A PNG figure (colour map, colour bar, scale bar).
    force : bool
        Replace existing files.

    Returns
    -------
    spec : Specimen
    facts : dict
    """
    if os.path.splitext(out)[1].lower() not in SAVE_EXTENSIONS:
        raise InputError(f"--out {out}: use a file name ending in " + ", ".join(SAVE_EXTENSIONS))
    for path, opt in ((out, "--out"), (preview, "--preview")):
        if path:
            check_output(path, overwrite=force, name=opt)
    if preview and os.path.abspath(preview) == os.path.abspath(out):
        raise InputError("--preview must be a different file from --out")
    spec = make_specimen(kind, shape, size_m, seed, artefacts)
    save_specimen(spec, out, overwrite=force)
    facts = {"kind": kind, "out": out, "shape": list(spec.shape), "x_size_m": spec.x_size_m,
             "y_size_m": spec.y_size_m, "pixel_size_m": list(spec.pixel_size_m), "z_min_m": float(spec.z_m.min()),
             "z_max_m": float(spec.z_m.max()), "seed": seed, "artefacts": artefacts}
    if preview:
        writers.write_png(preview, spec.z_m, spec.pixel_size_m, f"{kind} (seed {seed})", overwrite=force)
        facts["preview"] = preview
    return spec, facts
