"""``afmscan bench fuzz``: many seeded mutated files per reader, read in this process, counted.

The target (issue 25): 0 internal errors, 0 warnings and 0 slow reads over at least 20 000
files per reader; the suite runs 2 000 per reader (``tests/io/test_fuzz_readers.py``).
"""

from __future__ import annotations

import time

from .fuzz import READERS, fuzz_reader

__all__ = ["bench_fuzz"]


def bench_fuzz(per_reader=20_000, seed=0, readers=None, progress=None):
    """Fuzz every reader (or ``readers``) with ``per_reader`` mutated files each.

    Returns
    -------
    dict
        ``per_reader``, ``seed``, ``seconds``, ``readers`` (one :func:`~afmscan.bench.fuzz.fuzz_reader`
        report each) and ``internal_errors``/``warnings``/``slow``: the totals to keep at 0.
    """
    t0 = time.perf_counter()
    out = []
    for name in readers or READERS:
        r = fuzz_reader(name, per_reader, seed=seed)
        out.append(r)
        if progress is not None:
            progress(f"{name}: {r['files']} files, {r['ok']} read, {r['user_error']} refused, "
                     f"{r['internal_error']} internal errors, {r['warning']} warnings, {r['slow']} slow "
                     f"({r['seconds']:.1f} s, slowest {r['slowest_s'] * 1e3:.0f} ms)")
    return {"per_reader": per_reader, "seed": seed, "seconds": time.perf_counter() - t0, "readers": out,
            "internal_errors": sum(r["internal_error"] for r in out), "warnings": sum(r["warning"] for r in out),
            "slow": sum(r["slow"] for r in out)}
