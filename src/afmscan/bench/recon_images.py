"""Where the reconstruction benchmark's height maps come from: discovery, the calibration and
reported sets, loading, levelling and sizing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from skimage.transform import resize

from .._shared.errors import InputError
from .._shared.shared_data import shared_data_path
from ..io.level import level
from ..io.read import read_specimen


_REPO = Path(__file__).resolve().parents[3]

#: File types the benchmark reads: ``.npy`` (heights in metres; physical size from a sibling
#: ``index.json``) natively, the others through :func:`afmscan.io.read.read_specimen`.
IMAGE_EXTENSIONS = (".npy", ".gwy", ".gsf", ".png", ".tif", ".tiff", ".mi", ".nid")


def default_image_paths():
    """The default image source: ``../shared/data/afm`` (real maps) if it exists, else ``samples/``.

    Both are looked up relative to the working directory, then to the repository root. With
    the real maps comes their ``braker/`` folder (an Agilent ``.mi`` map and a DNA PNG);
    ``nid/`` is left out (the same two maps as ``circles``/``squares_holes``).
    """
    p = shared_data_path("afm", kind="dir")
    if p is not None:
        return [p] + ([p / "braker"] if (p / "braker").is_dir() else [])
    for base in (Path.cwd(), _REPO):
        if (base / "samples").is_dir():
            return [(base / "samples").resolve()]
    return []


#: Maps the reconstruction defaults were developed and tuned on (by benchmark name); the
#: others are the reported set (see docs/recon.md).
CALIBRATION = ("SBS-PMMA", "grid", "gold111_stm_Z", "PTO")


def image_set(name):
    """``"calibration"`` for a map in :data:`CALIBRATION`, else ``"reported"``."""
    return "calibration" if name in CALIBRATION else "reported"


def discover_images(paths):
    """List the height maps named by ``paths`` (directories or files).

    Parameters
    ----------
    paths : iterable of str or os.PathLike
        Directories (every file with an extension in ``IMAGE_EXTENSIONS`` directly
        inside, sorted) or files.

    Returns
    -------
    list of pathlib.Path

    Raises
    ------
    FileNotFoundError
        For a path that does not exist.
    ValueError
        For a file of another type.
    """
    found = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            found.extend(sorted(q for q in p.iterdir()
                                if q.is_file() and q.suffix.lower() in IMAGE_EXTENSIONS))
        elif p.is_file():
            if p.suffix.lower() not in IMAGE_EXTENSIONS:
                raise InputError(f"{p}: the benchmark reads height maps ({', '.join(IMAGE_EXTENSIONS)})")
            found.append(p)
        else:
            raise FileNotFoundError(f"no such image file or directory: {p}")
    uniq, seen = [], set()
    for q in found:
        if q.resolve() not in seen:
            seen.add(q.resolve())
            uniq.append(q)
    return uniq


def _index_entry(path):
    idx = path.parent / "index.json"
    if not idx.is_file():
        return {}
    try:
        return json.loads(idx.read_text()).get(path.name, {}) or {}
    except (OSError, ValueError):
        return {}


def _load(path):
    if path.suffix.lower() != ".npy":
        spec = read_specimen(path)
        return np.asarray(spec.z_m, dtype=np.float64), tuple(float(v) for v in spec.pixel_size_m)
    z = np.load(path, allow_pickle=False)
    if z.ndim != 2 or min(z.shape) < 8:
        raise InputError(f"{path}: expected a 2-D height map of at least 8x8, got {z.shape}")
    if not np.all(np.isfinite(z)):
        raise InputError(f"{path}: the height map has NaN or infinite pixels")
    meta = _index_entry(path)
    px = meta.get("pixel_size_m")
    return np.asarray(z, dtype=np.float64), (tuple(float(v) for v in px) if px else None)


def _name(path):
    stem = path.stem
    for suffix in ("_topo_fwd_m", "_height_m", "_fwd_m", "_m"):
        if stem.endswith(suffix):
            return stem[: -len(suffix)]
    return stem


def prepare_images(paths, sizes):
    """Load, level and size the benchmark images.

    Parameters
    ----------
    paths : list of pathlib.Path
        Height maps (see :func:`discover_images`): ``.npy`` in metres, with
        ``pixel_size_m`` from a sibling ``index.json`` if there is one; other formats carry
        their size.
    sizes : iterable of int
        Image sizes N (N x N) to run at. A square image of native size n is used at
        N = n, and at N = 2n after bicubic upsampling; a square map up to 8 px larger than
        N (e.g. a 258² PNG) is centre-cropped to N first; otherwise it is skipped at N.

    Returns
    -------
    images : list of dict
        ``name, size, upsampled, z`` (levelled heights, metres), ``pixel_size_m``.
    skipped : list of dict
        ``name, size, reason`` for each image left out at a size.
    """
    images, skipped = [], []
    for path in paths:
        z, px = _load(path)
        name = _name(path)
        zl = level(z)
        h, w = zl.shape
        crop = [n for n in sizes if h == w and 0 < h - n <= 8]
        if crop:
            n0 = crop[0]
            o = (h - n0) // 2
            zl = level(z[o:o + n0, o:o + n0])
            h = w = n0
        for n in sizes:
            if h != w:
                skipped.append({"name": name, "size": n, "reason": f"not square ({h}x{w})"})
            elif n == h:
                images.append({"name": name, "size": n, "upsampled": False, "z": zl,
                               "pixel_size_m": px})
            elif n == 2 * h:
                up = resize(zl, (n, n), order=3, mode="reflect", anti_aliasing=False,
                            preserve_range=True)
                images.append({"name": name, "size": n, "upsampled": True, "z": up,
                               "pixel_size_m": (px[0] / 2, px[1] / 2) if px else None})
            else:
                skipped.append({"name": name, "size": n,
                                "reason": f"native {h}x{w}: only native size or 2x upsampling"})
    return images, skipped
