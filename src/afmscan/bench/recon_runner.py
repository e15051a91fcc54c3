"""The reconstruction benchmark's runner: cases on a dask cluster or in-process, the warm-up that
keeps first-call costs out of the timings, the example reconstructions."""

from __future__ import annotations

import math
import os
import platform
import sys
import time

import numpy as np

from .._shared.cluster import check_workers, open_client, parse_scheduler
from .._shared.errors import InputError
from ..recon.api import METHODS, reconstruct
from .._shared.validate import check_choice
from .recon_cases import PATTERNS, make_cases, mupath_length_px, run_case
from .recon_images import prepare_images
from .recon_targets import REFERENCE, TARGETS, evaluate_targets


def warm_up():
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
    if REFERENCE not in methods:
        methods.append(REFERENCE)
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
        warm_up()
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
              "mupath_px": {str(s): mupath_length_px(s, mupath_px) for s in sizes}, "seed": seed,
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

        client.run(warm_up)
        n_workers = len(client.scheduler_info().get("workers", {})) or workers
        scattered = {k: client.scatter(im["z"], broadcast=False) for k, im in by_key.items()}
        # the slowest cases first, for a balanced finish
        order = sorted(range(len(cases)), key=lambda i: (-cases[i]["size"],
                                                         cases[i]["method"] != REFERENCE))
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
    ref = sorted((r for r in kept if r["method"] == REFERENCE and r["pattern"] == pat0),
                 key=lambda r: r["psnr_db"])
    name = ref[(len(ref) - 1) // 2]["image"] if ref else kept[0]["image"]
    z = next(im["z"] for im in images if im["name"] == name and im["size"] == size)
    ex = {"image": name, "size": size, "fraction": fraction, "truth": z.astype(np.float32),
          "recon": {}}
    for r in kept:
        if r["image"] == name:
            ex["recon"][(r["pattern"], r["method"])] = (r["recon"], r["psnr_db"])
    return ex
