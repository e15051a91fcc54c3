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
from .._shared.validate import check_shape
from ..io.specimen import Specimen, physical_size

__all__ = ["Artefacts", "KINDS", "DEFAULT_SIZE_M", "make_specimen", "cs20ng_grating", "line_grating",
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
DEFAULT_SIZE_M = {"grating": 5e-6, "lines": 5e-6, "dna": 1e-6, "particles": 2e-6}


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
    from scipy.spatial import cKDTree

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
    from scipy.ndimage import grey_dilation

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
KINDS = {"grating": cs20ng_grating, "lines": line_grating, "dna": dna_strands, "particles": particles}


def make_specimen(kind, shape=(512, 512), size_m=None, seed=0, artefacts=False, **params):
    """Generate a synthetic specimen of ``kind`` (``grating``, ``lines``, ``dna``, ``particles``).

    ``size_m`` defaults to :data:`DEFAULT_SIZE_M` of the kind (width; height from the shape,
    square pixels); ``params`` go to the generator.
    """
    if kind not in KINDS:
        raise InputError(f"unknown specimen kind {kind!r}; use one of {', '.join(KINDS)}")
    return KINDS[kind](shape, DEFAULT_SIZE_M[kind] if size_m is None else size_m, seed=seed,
                       artefacts=artefacts, **params)


def write_sample(kind, out, shape=(512, 512), size_m=None, seed=0, artefacts=False, preview=None, force=False):
    """``afmscan sample``: generate a synthetic specimen and write it (and a preview figure).

    Parameters
    ----------
    kind : {"grating", "lines", "dna", "particles"}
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
    import os

    from .._shared.fileio import check_output
    from ..io.specimen import SAVE_EXTENSIONS, save_specimen
    from ..io.writers import write_png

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
        write_png(preview, spec.z_m, spec.pixel_size_m, f"{kind} (seed {seed})", overwrite=force)
        facts["preview"] = preview
    return spec, facts
