"""Re-run some methods of a finished ``afmscan bench recon`` and merge them into its results.

The benchmark's patterns are fixed by seeds, so a method can be re-run on exactly the same
samples and paired with the reference (biharmonic) rows already measured, without paying for
biharmonic again. The merged result is written like the benchmark's (``write_outputs``);
``environment["rerun"]`` records what was re-run and when. Timing ratios then pair times
from two runs: compare CPU-time ratios (``cpu_s``), which depend less on the machine's load.

Run: ``python research/recon_rerun.py RESULTS.json --methods auto --out DIR``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from afmscan.bench.recon_bench import (warm_up, discover_images, evaluate_targets,
                          format_summary, prepare_images, run_case, write_outputs)

__all__ = ["rerun_methods", "main"]


def rerun_methods(result, methods, image_paths=None, progress=None):
    """Re-run ``methods`` on the cases of ``result`` (a loaded results.json) and merge.

    Only the images in ``image_paths`` (default: the run's) are re-run; other rows are kept.
    """
    cfg = result["config"]
    paths = discover_images(image_paths or cfg["images"])
    images, _ = prepare_images(paths, cfg["sizes"])
    by_key = {(im["name"], im["size"]): im for im in images}
    warm_up()
    redo = lambda r: r["method"] in methods and (r["image"], r["size"]) in by_key
    keep = [r for r in result["rows"] if not redo(r)]
    cases = {}
    for r in result["rows"]:
        if redo(r):
            case = {k: r[k] for k in ("image", "set", "size", "upsampled", "pattern", "fraction",
                                      "method", "seed", "mupath_px") if k in r}
            cases[(r["image"], r["size"], r["pattern"], r["fraction"], r["method"])] = case
    new = []
    for i, case in enumerate(cases.values(), 1):
        new.append(run_case(by_key[(case["image"], case["size"])]["z"], case))
        if progress:
            progress(i, len(cases))
    rows = keep + new
    order = cfg["methods"]
    rows.sort(key=lambda r: (r["size"], r["image"], r["pattern"], r["fraction"],
                             order.index(r["method"]) if r["method"] in order else 99))
    out = dict(result)
    out["rows"] = rows
    out["environment"] = {**result["environment"],
                          "rerun": {"methods": list(methods), "n_cases": len(new),
                                    "at": time.strftime("%Y-%m-%d %H:%M:%S")}}
    out["summary"] = evaluate_targets(rows, order)
    out["examples"] = None
    return out


def main(argv=None):
    p = argparse.ArgumentParser(prog="python research/recon_rerun.py",
                                description=__doc__.splitlines()[0])
    p.add_argument("results", help="results.json of a finished benchmark")
    p.add_argument("--methods", required=True, help="comma-separated methods to re-run")
    p.add_argument("--images", default=None, help="image paths (default: the run's)")
    p.add_argument("--out", required=True, help="output directory for the merged results")
    a = p.parse_args(argv)
    res = json.loads(Path(a.results).read_text())
    paths = a.images.split(",") if a.images else None
    merged = rerun_methods(res, a.methods.split(","), paths,
                           progress=lambda i, n: print(f"rerun: {i}/{n}", flush=True) if i % 12 == 0
                           or i == n else None)
    write_outputs(merged, a.out, overwrite=True)
    print(format_summary(merged))


if __name__ == "__main__":      # pragma: no cover
    main()
