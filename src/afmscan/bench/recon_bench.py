"""The reconstruction benchmark: quality and wall time per image x pattern x fraction x method.

Each real height map is levelled (plane, median of rows), sub-sampled with a seeded
pattern (random pixels or μ-paths), reconstructed by every method, and compared with the
full map (:func:`afmscan.recon.image_metrics`). Cases run in parallel on a
dask.distributed cluster (a local one by default: processes, one thread each, so every
timing is single-core) or synchronously in-process. The summary checks the issue's
targets and reports each as PASS or MISS with the measured figure.

Sizes: an image is used at its native size N, and at 2N by bicubic upsampling (marked
``upsampled``; for size scaling of the timings, its quality figures flatter the methods).
Other sizes are skipped and reported. μ-path length: ``mupath_px`` pixels, by default
``round(51 N / 512)`` (500 nm on a 5 µm, 512 px scan = 51 px, scaled with the pixel
count: 26 px at 256).
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
import zlib
from pathlib import Path

import numpy as np

from .._shared.cluster import check_workers, open_client, parse_scheduler
from .._shared.errors import InputError
from .._shared.shared_data import shared_data_path
from ..io.level import level
from ..plan.patterns import mupaths, random_pixels
from ..recon.api import BASELINES, METHODS, reconstruct
from ..recon.metrics import image_metrics
from .._shared.fileio import atomic_dir, write_text
from ..viz.save import save_figure
from .._shared.validate import check_choice

__all__ = ["discover_images", "prepare_images", "make_cases", "run_case", "run_recon_bench",
           "paired_cases", "evaluate_issue14", "image_set", "CALIBRATION", "TARGETS_14",
           "evaluate_targets", "format_summary", "write_outputs", "default_image_paths", "result_to_json",
           "PATTERNS", "TARGETS", "IMAGE_EXTENSIONS"]

PATTERNS = ("random", "mupath")

#: The issue's targets (figures used by :func:`evaluate_targets`).
TARGETS = {
    "random_fraction": 0.15,          # target 1: random 15 %
    "random_time_ratio": 1.0 / 3.0,   # ... in <= 1/3 of biharmonic's time, PSNR >= its
    "mupath_fractions": (0.10, 0.15),  # target 2: μ-paths at 10-15 %
    "mupath_gain_db": 3.0,            # ... >= 3 dB better than biharmonic
    "time_size": 512,                 # target 3: a 512² reconstruction
    "time_limit_s": 2.0,              # ... in <= 2 s on one core
}

#: Issue 14's targets, per image set (calibration / reported), against biharmonic per case.
TARGETS_14 = {
    "psnr_margin_db": 0.1,      # N1: PSNR >= biharmonic - 0.1 dB in every case ...
    "ssim_margin": 0.005,       # ... and SSIM >= biharmonic - 0.005
    "mean_gain_db": 2.0,        # N2: mean PSNR gain >= +2 dB
    "auto_size": 512,           # N3: a 512² auto reconstruction ...
    "auto_time_s": 1.0,         # ... in <= 1 s (median over cases)
    "auto_time_ratio": 1 / 3,   # ... and <= 1/3 of biharmonic's time (median of case ratios)
    "one_time_s": 0.3,          # N4: one 512² reconstruction <= 0.3 s (median)
}

_REFERENCE = "biharmonic"
_REPO = Path(__file__).resolve().parents[3]


# ----------------------------------------------------------------------------- images

#: File types the benchmark reads: ``.npy`` (heights in metres; physical size from a sibling
#: ``index.json``) natively, the others through :func:`afmscan.io.specimen.read_specimen`.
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
        try:
            from ..io.read import read_specimen
        except ImportError:   # pragma: no cover - the readers ship with afmscan.io
            raise InputError(f"{path}: only .npy height maps can be read here") from None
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
    from skimage.transform import resize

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


# ------------------------------------------------------------------------------ cases

def _seed(*parts):
    return zlib.crc32("|".join(str(p) for p in parts).encode()) & 0x7FFFFFFF


def _mupath_px(size, mupath_px):
    px = round(51 * size / 512) if mupath_px is None else int(mupath_px)
    return max(1, min(size, px))


def make_cases(images, fractions, patterns, methods, *, mupath_px=None, seed=0):
    """The benchmark cases: one dict per image x pattern x fraction x method.

    The sampling pattern of a case depends only on (image, size, pattern, fraction,
    seed) — all methods see the same samples — through a CRC-32 of those values.
    """
    cases = []
    for im in images:
        for pat in patterns:
            for frac in fractions:
                s = _seed(im["name"], im["size"], pat, f"{float(frac):.6f}", seed)
                for m in methods:
                    cases.append({"image": im["name"], "set": image_set(im["name"]),
                                  "size": im["size"],
                                  "upsampled": im["upsampled"], "pattern": pat,
                                  "fraction": float(frac), "method": m, "seed": s,
                                  "mupath_px": _mupath_px(im["size"], mupath_px)
                                  if pat == "mupath" else None})
    return cases


def _pattern(shape, case):
    if case["pattern"] == "random":
        return random_pixels(shape, case["fraction"], case["seed"])
    if case["pattern"] == "mupath":
        return mupaths(shape, case["fraction"], case["mupath_px"], case["seed"])[0]
    raise InputError(f"unknown pattern {case['pattern']!r}; use {', '.join(PATTERNS)}")


def run_case(z, case, keep=False):
    """Sample ``z`` as the case says, reconstruct, time and score it.

    Parameters
    ----------
    z : ndarray
        Levelled reference heights, metres.
    case : dict
        From :func:`make_cases`.
    keep : bool
        Also return the reconstruction (float32) under ``"recon"``.

    Returns
    -------
    dict
        The case plus ``fraction_actual``, ``psnr_db``, ``ssim``, ``rel_error``,
        ``time_s`` (wall time of the reconstruction call alone), ``cpu_s`` (its process CPU
        time, less sensitive to other jobs on a shared machine); for ``auto`` also
        ``choice``, ``choice_params`` and ``holdout_rms_m``.
    """
    mask = _pattern(z.shape, case)
    rows, cols = np.nonzero(mask)
    vals = z[mask]
    t0 = time.perf_counter()
    c0 = time.process_time()
    res = reconstruct(vals, rows, cols, z.shape, method=case["method"], return_info=True)
    dt = time.perf_counter() - t0
    cpu = time.process_time() - c0
    est = res.image
    out = dict(case)
    out.update(image_metrics(z, est))
    out["time_s"] = dt
    out["cpu_s"] = cpu
    if case["method"] == "auto":
        out["choice"] = res.method
        out["choice_params"] = res.params
        out["holdout_rms_m"] = res.holdout_rms_m
    out["fraction_actual"] = float(mask.mean())
    if keep:
        out["recon"] = est.astype(np.float32)
    return out


def _warmup():
    """Run every method once on a small image so first-call costs stay out of timings."""
    rng = np.random.default_rng(0)
    z = np.cumsum(np.cumsum(rng.standard_normal((32, 32)), 0), 1) * 1e-9
    m = rng.random((32, 32)) < 0.3
    r, c = np.nonzero(m)
    for name in METHODS:
        reconstruct(z[m], r, c, z.shape, method=name)
    return os.getpid()


def _keep(case, keep_size, keep_fraction):
    return case["size"] == keep_size and math.isclose(case["fraction"], keep_fraction)


def run_recon_bench(image_paths, *, fractions=(0.1, 0.15, 0.2, 0.3), patterns=PATTERNS,
                    methods=None, sizes=(256, 512), mupath_px=None, seed=0, scheduler=None,
                    workers=None, progress=None):
    """Run the reconstruction benchmark.

    Parameters
    ----------
    image_paths : list of path
        Height maps (see :func:`discover_images`).
    fractions : sequence of float
        Sampled fractions, each in (0, 1].
    patterns : sequence of {"random", "mupath"}
    methods : sequence of str, optional
        Method names (:data:`afmscan.recon.METHODS`); default all. Biharmonic is added
        when missing, as the targets are relative to it.
    sizes : sequence of int
        Image sizes (see :func:`prepare_images`).
    mupath_px : int, optional
        μ-path length in pixels; default ``round(51 N / 512)`` at size N.
    seed : int
        Base seed of all patterns.
    scheduler : str, optional
        ``None``: a local dask.distributed cluster of ``workers`` processes with one
        thread each, on 127.0.0.1 only. ``"synchronous"``: run in this process, one case
        after the other. Anything else: the address of a running dask scheduler (checked
        by :func:`afmscan._shared.cluster.parse_scheduler`).
    workers : int, optional
        Worker processes of the local cluster (default 2, fewer on a smaller machine; at most
        :func:`afmscan._shared.cluster.max_workers`).
    progress : callable, optional
        Called as ``progress(done, total)`` after each case.

    Returns
    -------
    dict
        ``config``, ``environment``, ``rows`` (one per case), ``skipped``, ``summary``
        (:func:`evaluate_targets`) and ``examples`` (reconstructions for the figure).
    """
    fractions = [float(f) for f in fractions]
    for f in fractions:
        if not (0 < f <= 1):
            raise InputError(f"fractions must be in (0, 1], got {f:g}")
    patterns = list(patterns)
    for p in patterns:
        if p not in PATTERNS:
            raise InputError(f"unknown pattern {p!r}; use {', '.join(PATTERNS)}")
    methods = list(METHODS) if methods is None else list(methods)
    for m in methods:
        check_choice("method", m, METHODS)
    if _REFERENCE not in methods:
        methods.append(_REFERENCE)
    sizes = [int(s) for s in sizes]
    if not sizes or any(s < 8 for s in sizes):
        raise InputError("sizes must be integers >= 8")
    workers = check_workers(workers)
    scheduler = parse_scheduler(scheduler)
    if not image_paths:
        raise InputError("no images to benchmark: pass --images DIR or FILES")
    images, skipped = prepare_images(image_paths, sizes)
    if not images:
        raise InputError("none of the images can be used at the requested sizes: "
                         + "; ".join(f"{s['name']} at {s['size']}: {s['reason']}" for s in skipped))
    cases = make_cases(images, fractions, patterns, methods, mupath_px=mupath_px, seed=seed)
    keep_size = min(im["size"] for im in images)
    keep_fraction = min(fractions, key=lambda f: abs(f - TARGETS["random_fraction"]))
    by_key = {(im["name"], im["size"]): im for im in images}
    t0 = time.perf_counter()
    rows = []
    if scheduler == "synchronous":
        _warmup()
        for i, case in enumerate(cases, 1):
            z = by_key[(case["image"], case["size"])]["z"]
            rows.append(run_case(z, case, keep=_keep(case, keep_size, keep_fraction)))
            if progress:
                progress(i, len(cases))
        n_workers = 1
    else:
        rows, n_workers = _run_dask(cases, by_key, scheduler, workers, progress,
                                    keep_size, keep_fraction)
    elapsed = time.perf_counter() - t0
    key = lambda r: (r["size"], r["image"], r["pattern"], r["fraction"], methods.index(r["method"]))
    rows.sort(key=key)
    examples = _examples(rows, images, keep_size, keep_fraction)
    for r in rows:
        r.pop("recon", None)
    config = {"images": [str(p) for p in image_paths], "fractions": fractions,
              "patterns": patterns, "methods": methods, "sizes": sizes,
              "mupath_px": {str(s): _mupath_px(s, mupath_px) for s in sizes}, "seed": seed,
              "scheduler": f"local cluster ({workers} processes x 1 thread)" if scheduler == "local" else scheduler,
              "workers": n_workers}
    env = {"python": sys.version.split()[0], "platform": platform.platform(),
           "cpu_count": os.cpu_count(), "numpy": np.__version__,
           "elapsed_s": elapsed, "n_cases": len(rows)}
    result = {"config": config, "environment": env, "rows": rows, "skipped": skipped,
              "images": [{"name": im["name"], "size": im["size"], "upsampled": im["upsampled"],
                          "pixel_size_m": im["pixel_size_m"]} for im in images]}
    result["summary"] = evaluate_targets(rows, methods)
    result["examples"] = examples
    return result


def _run_dask(cases, by_key, scheduler, workers, progress, keep_size, keep_fraction):
    with open_client(scheduler, workers) as client:
        from distributed import as_completed           # imported by open_client, signals held back

        client.run(_warmup)
        n_workers = len(client.scheduler_info().get("workers", {})) or workers
        scattered = {k: client.scatter(im["z"], broadcast=False) for k, im in by_key.items()}
        # the slowest cases first, for a balanced finish
        order = sorted(range(len(cases)), key=lambda i: (-cases[i]["size"],
                                                         cases[i]["method"] != _REFERENCE))
        futures = [client.submit(run_case, scattered[(cases[i]["image"], cases[i]["size"])],
                                 cases[i], _keep(cases[i], keep_size, keep_fraction),
                                 pure=False, priority=len(cases) - j)
                   for j, i in enumerate(order)]
        rows = []
        for k, fut in enumerate(as_completed(futures), 1):
            rows.append(fut.result())
            if progress:
                progress(k, len(futures))
        return rows, n_workers


def _examples(rows, images, size, fraction):
    """Reconstructions of the median image (by biharmonic PSNR at random ~15 %)."""
    kept = [r for r in rows if "recon" in r]
    if not kept:
        return None
    pat0 = "random" if any(r["pattern"] == "random" for r in kept) else kept[0]["pattern"]
    ref = sorted((r for r in kept if r["method"] == _REFERENCE and r["pattern"] == pat0),
                 key=lambda r: r["psnr_db"])
    name = ref[(len(ref) - 1) // 2]["image"] if ref else kept[0]["image"]
    z = next(im["z"] for im in images if im["name"] == name and im["size"] == size)
    ex = {"image": name, "size": size, "fraction": fraction, "truth": z.astype(np.float32),
          "recon": {}}
    for r in kept:
        if r["image"] == name:
            ex["recon"][(r["pattern"], r["method"])] = (r["recon"], r["psnr_db"])
    return ex


# ---------------------------------------------------------------------------- targets

def _median(xs):
    xs = [x for x in xs if x is not None and np.isfinite(x)]
    return float(np.median(xs)) if xs else float("nan")


def _sel(rows, **kw):
    out = []
    for r in rows:
        ok = True
        for k, v in kw.items():
            if k == "fraction":
                ok = ok and math.isclose(r["fraction"], v, abs_tol=1e-9)
            else:
                ok = ok and r[k] == v
        if ok:
            out.append(r)
    return out


def evaluate_targets(rows, methods):
    """Check the issue's targets on benchmark rows.

    * T1, per size: at random 15 %, a method's median PSNR over images is at least
      biharmonic's and its median time ratio ``t / t_biharmonic`` (paired per image) is at
      most 1/3.
    * T2, per size: on μ-paths at each of 10 % and 15 % (those run), a method's median
      PSNR over images is at least 3 dB above biharmonic's.
    * T3: at size 512, a method's median wall time (all cases, one core) is at most 2 s.

    Returns
    -------
    dict
        ``targets``: a list of per-target dicts with per-method figures and ``status``
        ("PASS", "MISS" or "not run"), and ``medians``: median PSNR, SSIM, relative error
        and time per size x pattern x fraction x method.
    """
    cs = [m for m in methods if m not in BASELINES]
    sizes = sorted({r["size"] for r in rows})
    targets = []
    # T1
    f1 = TARGETS["random_fraction"]
    for s in sizes:
        ref = _sel(rows, size=s, pattern="random", fraction=f1, method=_REFERENCE)
        t = {"id": "T1", "size": s,
             "statement": f"random {f1:.0%}: median PSNR >= biharmonic's in <= 1/3 of its time",
             "reference": None, "methods": {}, "status": "not run"}
        if ref:
            ref_psnr = _median([r["psnr_db"] for r in ref])
            ref_t = {r["image"]: r["time_s"] for r in ref}
            t["reference"] = {"psnr_db": ref_psnr, "time_s": _median(list(ref_t.values()))}
            for m in cs:
                mr = _sel(rows, size=s, pattern="random", fraction=f1, method=m)
                if not mr:
                    continue
                psnr = _median([r["psnr_db"] for r in mr])
                ratio = _median([r["time_s"] / ref_t[r["image"]] for r in mr if r["image"] in ref_t])
                ok = psnr >= ref_psnr and ratio <= TARGETS["random_time_ratio"]
                t["methods"][m] = {"psnr_db": psnr, "delta_db": psnr - ref_psnr,
                                   "time_s": _median([r["time_s"] for r in mr]),
                                   "time_ratio": ratio, "status": "PASS" if ok else "MISS"}
            t["status"] = _overall(t["methods"])
        targets.append(t)
    # T2
    fr2 = TARGETS["mupath_fractions"]
    for s in sizes:
        t = {"id": "T2", "size": s,
             "statement": f"mu-paths {fr2[0]:.0%}-{fr2[-1]:.0%}: median PSNR >= biharmonic's "
                          f"+ {TARGETS['mupath_gain_db']:g} dB",
             "reference": {}, "methods": {}, "status": "not run"}
        fracs = [f for f in fr2 if _sel(rows, size=s, pattern="mupath", fraction=f, method=_REFERENCE)]
        if fracs:
            t["mupath_px"] = _sel(rows, size=s, pattern="mupath")[0]["mupath_px"]
            for f in fracs:
                t["reference"][f"{f:g}"] = _median(
                    [r["psnr_db"] for r in _sel(rows, size=s, pattern="mupath", fraction=f,
                                                method=_REFERENCE)])
            for m in cs:
                deltas = {}
                for f in fracs:
                    mr = _sel(rows, size=s, pattern="mupath", fraction=f, method=m)
                    if mr:
                        deltas[f"{f:g}"] = _median([r["psnr_db"] for r in mr]) - t["reference"][f"{f:g}"]
                if deltas:
                    ok = min(deltas.values()) >= TARGETS["mupath_gain_db"]
                    t["methods"][m] = {"delta_db": deltas, "status": "PASS" if ok else "MISS"}
            t["status"] = _overall(t["methods"])
        targets.append(t)
    # T3
    s3 = TARGETS["time_size"]
    t = {"id": "T3", "size": s3,
         "statement": f"a {s3}x{s3} reconstruction in <= {TARGETS['time_limit_s']:g} s on one core "
                      f"(median over all cases)",
         "reference": None, "methods": {}, "status": "not run"}
    if s3 in sizes:
        for m in methods:
            mr = _sel(rows, size=s3, method=m)
            if mr:
                tm = _median([r["time_s"] for r in mr])
                t["methods"][m] = {"time_s": tm, "max_time_s": float(max(r["time_s"] for r in mr)),
                                   "status": "PASS" if tm <= TARGETS["time_limit_s"] else "MISS"}
        t["status"] = _overall({k: v for k, v in t["methods"].items() if k in cs})
    targets.append(t)
    medians = []
    keys = sorted({(r["size"], r["pattern"], r["fraction"]) for r in rows})
    for s, p, f in keys:
        for m in methods:
            mr = _sel(rows, size=s, pattern=p, fraction=f, method=m)
            if mr:
                medians.append({"size": s, "pattern": p, "fraction": f, "method": m,
                                "n_images": len(mr),
                                "psnr_db": _median([r["psnr_db"] for r in mr]),
                                "ssim": _median([r["ssim"] for r in mr]),
                                "rel_error": _median([r["rel_error"] for r in mr]),
                                "time_s": _median([r["time_s"] for r in mr])})
    targets.extend(evaluate_issue14(rows, methods))
    return {"targets": targets, "medians": medians}


def paired_cases(rows, method):
    """Each case of ``method`` with biharmonic's figures on the same samples.

    Returns
    -------
    list of dict
        ``image, set, size, upsampled, pattern, fraction, psnr_db, ssim, time_s``, the
        biharmonic ``ref_psnr_db, ref_ssim, ref_time_s``, and ``d_psnr_db``, ``d_ssim``,
        ``time_ratio``; ``choice`` for ``auto``.
    """
    key = lambda r: (r["image"], r["size"], r["pattern"], round(r["fraction"], 9))
    ref = {key(r): r for r in rows if r["method"] == _REFERENCE}
    out = []
    for r in rows:
        if r["method"] != method or key(r) not in ref:
            continue
        b = ref[key(r)]
        out.append({"image": r["image"], "set": r.get("set", image_set(r["image"])),
                    "size": r["size"], "upsampled": r["upsampled"], "pattern": r["pattern"],
                    "fraction": r["fraction"], "psnr_db": r["psnr_db"], "ssim": r["ssim"],
                    "time_s": r["time_s"], "ref_psnr_db": b["psnr_db"], "ref_ssim": b["ssim"],
                    "ref_time_s": b["time_s"], "d_psnr_db": r["psnr_db"] - b["psnr_db"],
                    "d_ssim": r["ssim"] - b["ssim"], "time_ratio": r["time_s"] / b["time_s"],
                    "cpu_s": r.get("cpu_s"), "cpu_ratio": (r["cpu_s"] / b["cpu_s"]
                                                           if r.get("cpu_s") and b.get("cpu_s") else None),
                    "choice": r.get("choice")})
    return out


def evaluate_issue14(rows, methods):
    """Issue 14's targets per image set, for every non-baseline method.

    * N1: in every case PSNR >= biharmonic - 0.1 dB and SSIM >= biharmonic - 0.005;
    * N2: mean PSNR gain over biharmonic >= +2 dB;
    * N3: ``auto`` at 512²: median time <= 1 s and median time ratio <= 1/3;
    * N4: one 512² reconstruction (each method): median time <= 0.3 s.

    Returns
    -------
    list of dict
        ``id``, ``set``, ``statement``, ``methods`` (``{name: {"text", "status", ...}}``),
        ``status`` (PASS when ``auto`` passes, or, without ``auto``, any method).
    """
    T = TARGETS_14
    cs = [m for m in methods if m not in BASELINES]
    out = []
    for st in ("calibration", "reported"):
        sub = [r for r in rows if r.get("set", image_set(r["image"])) == st]
        if not sub:
            continue
        n1 = {"id": "N1", "set": st, "methods": {},
              "statement": f"every case: PSNR >= biharmonic - {T['psnr_margin_db']:g} dB and "
                           f"SSIM >= biharmonic - {T['ssim_margin']:g}"}
        n2 = {"id": "N2", "set": st, "methods": {},
              "statement": f"mean PSNR gain over biharmonic >= +{T['mean_gain_db']:g} dB"}
        n4 = {"id": "N4", "set": st, "methods": {},
              "statement": f"one {T['auto_size']}² reconstruction <= {T['one_time_s']:g} s (median)"}
        for m in cs:
            pc = paired_cases(sub, m)
            if not pc:
                continue
            bad = [p for p in pc if p["d_psnr_db"] < -T["psnr_margin_db"]
                   or p["d_ssim"] < -T["ssim_margin"]]
            worst_p = min(p["d_psnr_db"] for p in pc)
            worst_s = min(p["d_ssim"] for p in pc)
            n1["methods"][m] = {"n_cases": len(pc), "n_fail": len(bad),
                                "worst_d_psnr_db": worst_p, "worst_d_ssim": worst_s,
                                "fails": [f"{p['image']} {p['size']} {p['pattern']} "
                                          f"{p['fraction']:g}" for p in bad],
                                "status": "PASS" if not bad else "MISS",
                                "text": f"{len(pc) - len(bad)}/{len(pc)} cases pass; worst "
                                        f"{worst_p:+.2f} dB, SSIM {worst_s:+.4f}"}
            gain = float(np.mean([p["d_psnr_db"] for p in pc]))
            n2["methods"][m] = {"mean_gain_db": gain, "status": "PASS" if gain >= T["mean_gain_db"]
                                else "MISS", "text": f"mean {gain:+.2f} dB over {len(pc)} cases"}
            big = [p for p in pc if p["size"] == T["auto_size"]]
            if big:
                tm = _median([p["time_s"] for p in big])
                n4["methods"][m] = {"time_s": tm, "status": "PASS" if tm <= T["one_time_s"] else "MISS",
                                    "text": f"median {tm:.3f} s, max "
                                            f"{max(p['time_s'] for p in big):.3f} s"}
        n3 = {"id": "N3", "set": st, "methods": {},
              "statement": f"auto at {T['auto_size']}²: median <= {T['auto_time_s']:g} s and <= 1/3 "
                           f"of biharmonic's time"}
        big = [p for p in paired_cases(sub, "auto") if p["size"] == T["auto_size"]]
        if big:
            tm = _median([p["time_s"] for p in big])
            ratio = _median([p["time_ratio"] for p in big])
            ok = tm <= T["auto_time_s"] and ratio <= T["auto_time_ratio"]
            n3["methods"]["auto"] = {"time_s": tm, "time_ratio": ratio, "status": "PASS" if ok else "MISS",
                                     "text": f"median {tm:.3f} s (max {max(p['time_s'] for p in big):.3f} s)"
                                             f", {ratio:.3f} x biharmonic (max "
                                             f"{max(p['time_ratio'] for p in big):.3f})"}
        for t in (n1, n2, n3, n4):
            ms = t["methods"]
            if not ms:
                t["status"] = "not run"
            elif "auto" in ms:
                t["status"] = ms["auto"]["status"]
            else:
                t["status"] = _overall(ms)
            out.append(t)
    return out


def _overall(per_method):
    """PASS when at least one compressed-sensing method passes (the best one is named)."""
    if not per_method:
        return "not run"
    return "PASS" if any(v["status"] == "PASS" for v in per_method.values()) else "MISS"


def format_summary(result):
    """Plain-text summary: each target, the measured figures per method, PASS/MISS."""
    cfg, env, summ = result["config"], result["environment"], result["summary"]
    names = sorted({r["image"] for r in result["rows"]})
    ups = sorted({r["size"] for r in result["rows"] if r["upsampled"]})
    lines = [f"afmscan bench recon: {len(names)} images ({', '.join(names)}), sizes "
             f"{', '.join(str(s) for s in sorted({r['size'] for r in result['rows']}))}"
             + (f" ({', '.join(map(str, ups))} upsampled 2x)" if ups else "")
             + f"; {env['n_cases']} cases in {env['elapsed_s']:.0f} s on {cfg['workers']} worker(s)"]
    for s in result["skipped"]:
        lines.append(f"  skipped {s['name']} at {s['size']}: {s['reason']}")
    for t in summ["targets"]:
        head = f"{t['id']} [{t['status']}] {t['statement']}"
        if t["id"].startswith("N"):
            lines.append(head + f" - {t['set']} set")
            for m, v in t["methods"].items():
                lines.append(f"    {m:<10} {v['text']}  {v['status']}")
            continue
        if t["id"] != "T3":
            head += f" - size {t['size']}"
            if t.get("mupath_px"):
                head += f", mu-path {t['mupath_px']} px"
        lines.append(head)
        if t["status"] == "not run":
            lines.append("    not run (case not in this benchmark)")
            continue
        if t["id"] == "T1":
            ref = t["reference"]
            lines.append(f"    biharmonic: {ref['psnr_db']:.2f} dB, {ref['time_s']:.3f} s")
            for m, v in t["methods"].items():
                lines.append(f"    {m:<10} {v['psnr_db']:6.2f} dB ({v['delta_db']:+.2f} dB), "
                             f"{v['time_s']:.3f} s = {v['time_ratio']:.2f} x biharmonic  {v['status']}")
        elif t["id"] == "T2":
            ref = ", ".join(f"{float(k):.0%}: {v:.2f} dB" for k, v in t["reference"].items())
            lines.append(f"    biharmonic: {ref}")
            for m, v in t["methods"].items():
                d = ", ".join(f"{d:+.2f} dB at {float(k):.0%}" for k, d in v["delta_db"].items())
                lines.append(f"    {m:<10} {d}  {v['status']}")
        else:
            for m, v in t["methods"].items():
                tag = v["status"] if m not in BASELINES else "(baseline)"
                lines.append(f"    {m:<10} median {v['time_s']:.3f} s, max {v['max_time_s']:.3f} s  {tag}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- outputs

def _markdown(result):
    summ = result["summary"]
    out = ["# Reconstruction benchmark", "", "```", format_summary(result), "```", "",
           "## Medians over images", "",
           "| size | pattern | fraction | method | images | PSNR (dB) | SSIM | rel. error | time (s) |",
           "|---:|---|---:|---|---:|---:|---:|---:|---:|"]
    for m in summ["medians"]:
        out.append(f"| {m['size']} | {m['pattern']} | {m['fraction']:g} | {m['method']} | "
                   f"{m['n_images']} | {m['psnr_db']:.2f} | {m['ssim']:.3f} | "
                   f"{m['rel_error']:.3f} | {m['time_s']:.3f} |")
    methods = result["config"]["methods"]
    for m in [m for m in methods if m not in BASELINES]:
        pc = paired_cases(result["rows"], m)
        if not pc:
            continue
        out += ["", f"## {m} against biharmonic, per case", "",
                "| set | image | size | pattern | fraction | PSNR (dB) | Δ PSNR | SSIM | Δ SSIM | "
                "time (s) | × biharmonic | choice |",
                "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---|"]
        for p in sorted(pc, key=lambda p: (p["set"], p["image"], p["size"], p["pattern"], p["fraction"])):
            out.append(f"| {p['set']} | {p['image']} | {p['size']}{' (up)' if p['upsampled'] else ''} | "
                       f"{p['pattern']} | {p['fraction']:g} | {p['psnr_db']:.2f} | {p['d_psnr_db']:+.2f} | "
                       f"{p['ssim']:.3f} | {p['d_ssim']:+.4f} | {p['time_s']:.3f} | {p['time_ratio']:.3f} | "
                       f"{p['choice'] or ''} |")
        for st in ("calibration", "reported"):
            q = [p for p in pc if p["set"] == st]
            if q:
                out.append(f"| **{st} mean** | {len(q)} cases | | | | "
                           f"{np.mean([p['psnr_db'] for p in q]):.2f} | "
                           f"{np.mean([p['d_psnr_db'] for p in q]):+.2f} | "
                           f"{np.mean([p['ssim'] for p in q]):.3f} | "
                           f"{np.mean([p['d_ssim'] for p in q]):+.4f} | "
                           f"{np.mean([p['time_s'] for p in q]):.3f} | "
                           f"{np.median([p['time_ratio'] for p in q]):.3f} (median) | |")
    out += ["", "## All cases", "",
            "| image | size | pattern | fraction | method | PSNR (dB) | SSIM | rel. error | time (s) |",
            "|---|---:|---|---:|---|---:|---:|---:|---:|"]
    for r in result["rows"]:
        out.append(f"| {r['image']}{' (up)' if r['upsampled'] else ''} | {r['size']} | "
                   f"{r['pattern']} | {r['fraction']:g} | {r['method']} | {r['psnr_db']:.2f} | "
                   f"{r['ssim']:.3f} | {r['rel_error']:.3f} | {r['time_s']:.3f} |")
    return "\n".join(out) + "\n"


_CSV_COLS = ("image", "set", "size", "upsampled", "pattern", "fraction", "fraction_actual",
             "mupath_px", "method", "psnr_db", "ssim", "rel_error", "time_s", "cpu_s", "seed", "choice",
             "holdout_rms_m")


def _csv(rows):
    lines = [",".join(_CSV_COLS)]
    for r in rows:
        vals = []
        for c in _CSV_COLS:
            v = r.get(c)
            vals.append("" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)))
        lines.append(",".join(vals))
    return "\n".join(lines) + "\n"


def result_to_json(result):
    """The benchmark result as plain JSON-able data (no example images; NaN -> null)."""
    def clean(o):
        if isinstance(o, dict):
            return {str(k): clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, (np.floating, float)):
            return None if not np.isfinite(o) else float(o)
        if isinstance(o, np.integer):
            return int(o)
        if isinstance(o, np.bool_):
            return bool(o)
        return o
    return clean({k: v for k, v in result.items() if k != "examples"})


def _figure_quality(result):
    from matplotlib.figure import Figure

    med = result["summary"]["medians"]
    sizes = sorted({m["size"] for m in med})
    pats = [p for p in PATTERNS if any(m["pattern"] == p for m in med)]
    methods = result["config"]["methods"]
    fig = Figure(figsize=(5.2 * len(pats), 3.8 * len(sizes)), dpi=100)
    axes = fig.subplots(len(sizes), len(pats), squeeze=False)
    for i, s in enumerate(sizes):
        for j, p in enumerate(pats):
            ax = axes[i][j]
            for m in methods:
                pts = sorted((x["fraction"], x["psnr_db"]) for x in med
                             if x["size"] == s and x["pattern"] == p and x["method"] == m)
                if pts:
                    ls = "--" if m in BASELINES else "-"
                    ax.plot([a * 100 for a, _ in pts], [b for _, b in pts], ls, marker="o", ms=3,
                            label=m)
            ax.set_title(f"{p}, {s}x{s}" + (" (upsampled)" if any(
                r["upsampled"] for r in result["rows"] if r["size"] == s) else ""))
            ax.set_xlabel("sampled fraction (%)")
            ax.set_ylabel("median PSNR (dB)")
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def _figure_examples(result):
    from matplotlib.figure import Figure

    ex = result.get("examples")
    if not ex:
        return None
    methods = result["config"]["methods"]
    pats = [p for p in PATTERNS if any(k[0] == p for k in ex["recon"])]
    truth = ex["truth"] * 1e9
    lo, hi = np.percentile(truth, [0.5, 99.5])
    ncol = len(methods) + 1
    fig = Figure(figsize=(2.1 * ncol, 2.3 * len(pats) + 0.4), dpi=100)
    axes = fig.subplots(len(pats), ncol, squeeze=False)
    for i, p in enumerate(pats):
        axes[i][0].imshow(truth, cmap="afmhot", vmin=lo, vmax=hi, interpolation="nearest")
        axes[i][0].set_title(f"full ({p} row)", fontsize=8)
        for j, m in enumerate(methods, 1):
            ax = axes[i][j]
            if (p, m) in ex["recon"]:
                img, psnr = ex["recon"][(p, m)]
                ax.imshow(img * 1e9, cmap="afmhot", vmin=lo, vmax=hi, interpolation="nearest")
                ax.set_title(f"{m}\n{p} {psnr:.1f} dB", fontsize=8)
        for ax in axes[i]:
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(f"{ex['image']} {ex['size']}x{ex['size']}, {ex['fraction']:.0%} sampled", fontsize=9)
    fig.tight_layout()
    return fig


def write_outputs(result, out_dir, *, overwrite=False):
    """Write ``results.csv``, ``results.json``, ``results.md`` and the two figures into ``out_dir``,
    whole or not at all (:func:`afmscan._shared.fileio.atomic_dir`; missing parents are made).

    Returns
    -------
    list of pathlib.Path
    """
    out = Path(out_dir)
    text = {"results.csv": _csv(result["rows"]),
            "results.json": json.dumps(result_to_json(result), indent=1, allow_nan=False) + "\n",
            "results.md": _markdown(result)}
    figs = {"quality_vs_fraction.png": _figure_quality(result),
            "examples.png": _figure_examples(result)}
    names = list(text) + [n for n, fig in figs.items() if fig is not None]
    with atomic_dir(out, overwrite=overwrite, parents=True) as tmp:
        for n, t in text.items():
            write_text(Path(tmp) / n, t)
        for n, fig in figs.items():
            if fig is not None:
                save_figure(fig, Path(tmp) / n, dpi=100)
    return [out / n for n in names]
