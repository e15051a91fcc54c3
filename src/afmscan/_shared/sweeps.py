"""Parameter sweeps through dask.distributed, with a result cache keyed by the parameters.

:class:`SweepRunner` runs ``fn(case)`` for every ``case`` (a JSON-able dict) and returns
the results in order. Each result is stored as ``<cache>/<key>.json`` where ``key`` hashes
the case together with ``key_extra`` (the model fingerprint, the kind of job, a version),
so a re-run skips finished cases and a changed model or code version recomputes.

Schedulers:

``None`` / ``"local"``
    A ``LocalCluster`` of processes (default 2 workers x 1 thread: this machine has two
    cores shared with others), on 127.0.0.1 only, started and closed by the runner, its
    scratch space removed (:func:`afmscan._shared.cluster.local_client`).
``"synchronous"``
    In this process, one case after the other (tests, debugging).
an address (``tcp://host:8786`` or ``host:8786``)
    An existing dask scheduler.

Progress goes to stderr (tqdm), one tick per finished case.
"""

from __future__ import annotations

import json
import os
import sys

from .cache import cache_dir, cache_key, read_entry, replaceable_entry
from .cluster import check_workers, open_client, parse_scheduler
from .errors import InputError
from .fileio import atomic_open
from .jsonutil import json_default as _json_default
from tqdm import tqdm

__all__ = ["SweepRunner", "default_cache_dir", "case_key"]


def default_cache_dir():
    """The one afmscan cache folder, :func:`afmscan._shared.cache.cache_dir` (``AFMSCAN_CACHE_DIR`` honoured).

    Examples
    --------
    >>> import os
    >>> os.environ["AFMSCAN_CACHE_DIR"] = "/tmp/afmscan-doc-cache"
    >>> default_cache_dir()
    '/tmp/afmscan-doc-cache'
    >>> del os.environ["AFMSCAN_CACHE_DIR"]
    """
    return cache_dir()


def _digest(result):
    """Key of a result's canonical JSON: a cache entry whose result does not match is recomputed."""
    try:
        text = json.dumps(result, sort_keys=True, default=_json_default, allow_nan=True)
    except (TypeError, ValueError, RecursionError):
        return None
    return cache_key("result", text)


def case_key(case, key_extra=None):
    """Stable key of a case and its context (sorted JSON through :func:`afmscan._shared.cache.cache_key`).

    Examples
    --------
    >>> case_key({"a": 1, "b": 2}) == case_key({"b": 2, "a": 1})
    True
    >>> len(case_key({"a": 1}))
    24
    """
    blob = json.dumps({"case": case, "extra": key_extra or {}}, sort_keys=True, default=_json_default)
    return cache_key("case", blob)[:24]


class SweepRunner:
    """Run a sweep with caching (see module docstring).

    Parameters
    ----------
    cache_dir : str, optional
        Default :func:`default_cache_dir`; results go to its ``sweeps`` subfolder.
    scheduler : str, optional
        ``None``/``"local"``, ``"synchronous"`` or a scheduler address (checked here, see
        :func:`afmscan._shared.cluster.parse_scheduler`).
    n_workers, threads_per_worker : int
        Size of the local cluster (default 2 workers, fewer on a smaller machine; at most the
        cores and the memory budget allow, see :func:`afmscan._shared.cluster.check_workers`).
    progress : bool
        Progress bar on stderr.
    use_cache : bool
        Read finished results from the cache (they are always written).

    Attributes
    ----------
    last_stats : dict
        ``cached``, ``computed``, ``cache_dir`` and ``scheduler`` of the last call.
    """

    def __init__(self, cache_dir=None, scheduler=None, n_workers=None, threads_per_worker=1, progress=True,
                 use_cache=True):
        self.cache_dir = os.path.join(os.fspath(cache_dir or default_cache_dir()), "sweeps")
        self.scheduler = parse_scheduler(scheduler)
        self.threads_per_worker = int(threads_per_worker)
        self.n_workers = check_workers(n_workers, self.threads_per_worker)
        self.progress = bool(progress)
        self.use_cache = bool(use_cache)
        self.last_stats = {}

    # -- cache -------------------------------------------------------------------------
    def _path(self, key):
        return os.path.join(self.cache_dir, key + ".json")

    def _load(self, key, case):
        if not self.use_cache:
            return None
        # an entry that is not a regular file of a sane size is refused (read_entry warns); a damaged
        # one (truncated, edited, not JSON, not ours) is recomputed, never trusted
        data = read_entry(self._path(key))
        if data is None:
            return None
        try:
            rec = json.loads(data.decode("utf-8"))
        except (ValueError, RecursionError):
            return None
        if not isinstance(rec, dict) or rec.get("key") != key or "result" not in rec:
            return None
        if rec.get("sha256") != _digest(rec["result"]):
            return None
        return rec["result"]

    def _store(self, key, case, key_extra, result):
        os.makedirs(self.cache_dir, exist_ok=True)
        result = json.loads(json.dumps(result, default=_json_default))
        rec = {"key": key, "case": case, "extra": key_extra or {}, "result": result, "sha256": _digest(result)}
        if replaceable_entry(self._path(key)):
            with atomic_open(self._path(key), "w", overwrite=True) as fh:
                json.dump(rec, fh, default=_json_default)
        # round trip through JSON so that cached and fresh results look the same
        return json.loads(json.dumps(result, default=_json_default))

    # -- run ---------------------------------------------------------------------------
    def __call__(self, fn, cases, key_extra=None):
        try:                                   # the cache must be writable before any case runs
            os.makedirs(self.cache_dir, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--cache {self.cache_dir}: cannot create the result cache ({exc.strerror})") from None
        if not os.access(self.cache_dir, os.W_OK | os.X_OK):
            raise InputError(f"--cache {self.cache_dir}: the result cache is not writable")
        cases = list(cases)
        keys = [case_key(c, key_extra) for c in cases]
        results = [self._load(k, c) for k, c in zip(keys, cases)]
        pending = [i for i, r in enumerate(results) if r is None]
        sched = self.scheduler
        self.last_stats = {"cases": len(cases), "cached": len(cases) - len(pending), "computed": len(pending),
                           "cache_dir": self.cache_dir, "scheduler": sched}
        if not pending:
            return results
        bar = self._bar(len(pending))
        try:
            if sched == "synchronous":
                for i in pending:
                    results[i] = self._store(keys[i], cases[i], key_extra, fn(cases[i]))
                    bar.update(1)
            else:
                self._run_dask(fn, cases, keys, pending, results, key_extra, sched, bar)
        finally:
            bar.close()
        return results

    def _bar(self, total):
        return tqdm(total=total, file=sys.stderr, disable=not self.progress, desc="sweep", unit="case",
                    leave=False)

    def _run_dask(self, fn, cases, keys, pending, results, key_extra, sched, bar):
        with open_client(sched, self.n_workers, self.threads_per_worker) as client:
            from distributed import as_completed       # imported by open_client, signals held back

            futures = {client.submit(fn, cases[i], pure=False): i for i in pending}
            for fut in as_completed(futures):
                i = futures[fut]
                results[i] = self._store(keys[i], cases[i], key_extra, fut.result())
                bar.update(1)
