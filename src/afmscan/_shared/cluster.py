"""The dask clusters afmscan starts or joins: on loopback only, sized by the machine, leaving nothing behind.

Rules, in one place for every command with ``--workers`` / ``--scheduler``:

- :func:`check_workers`: a local cluster has at most as many worker threads as this process
  may use cores (``os.sched_getaffinity``, else ``os.cpu_count``), and its workers fit the
  memory budget (:mod:`afmscan._shared.budget`) at :data:`WORKER_MEMORY_BYTES` each.
  A larger request is refused before anything is spawned.
- :func:`parse_scheduler`: ``--scheduler`` is checked before use (``local``, ``synchronous``,
  or ``tcp://HOST:PORT`` / ``tls://HOST:PORT`` / ``HOST:PORT``).
- :func:`local_client`: the scheduler, the workers and the dashboard listen on 127.0.0.1
  only (dask's dashboard listens on 0.0.0.0 unless told otherwise), and the cluster's scratch
  space is a private temporary folder removed at the end, also on an error, Ctrl-C or SIGTERM
  (dask otherwise leaves ``dask-scratch-space/`` in the temporary folder).
- :func:`remote_client`: an existing scheduler is reached within :data:`CONNECT_TIMEOUT_S`
  or the run stops with one line. :func:`open_client` picks one of the two.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import tempfile
from urllib.parse import urlsplit

from .budget import format_bytes, max_memory_bytes
from .errors import InputError
from .fileio import _signals_deferred     # the one way Ctrl-C/SIGTERM are held back for a few statements

__all__ = ["LOOPBACK", "WORKER_MEMORY_BYTES", "CONNECT_TIMEOUT_S", "DEFAULT_WORKERS", "usable_cores",
           "max_workers", "check_workers", "default_workers", "parse_scheduler", "local_client", "remote_client",
           "open_client"]

#: The only interface a local cluster listens on.
LOOPBACK = "127.0.0.1"
#: Memory of one worker process counted against the budget: the interpreter with numpy, scipy
#: and numba imported and running a case (310 MiB resident at its peak for tune's cases, 350 MiB
#: for a light compare worker, measured with psutil), rounded up. A case's own arrays are
#: checked against the budget where the case is sized (a 256 px compare case peaked at 1.5 GiB).
WORKER_MEMORY_BYTES = 512 << 20
#: How long to wait for an existing scheduler to answer.
CONNECT_TIMEOUT_S = 10.0
#: Workers of a local cluster unless asked otherwise (capped by :func:`max_workers`).
DEFAULT_WORKERS = 2
_SCHEMES = ("tcp", "tls")
_DEFAULT_PORT = 8786


def usable_cores():
    """The cores this process may run on (its CPU affinity, else ``os.cpu_count()``, at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def max_workers(threads_per_worker=1):
    """The most workers a local cluster may have: the cores, and the memory budget."""
    by_cores = usable_cores() // max(1, int(threads_per_worker))
    by_memory = max_memory_bytes() // WORKER_MEMORY_BYTES
    return max(1, min(by_cores, by_memory))


def default_workers(threads_per_worker=1):
    """:data:`DEFAULT_WORKERS`, or fewer on a smaller machine or budget."""
    return min(DEFAULT_WORKERS, max_workers(threads_per_worker))


def check_workers(n_workers, threads_per_worker=1, option="--workers"):
    """``n_workers`` as an int if a local cluster of that size fits the machine, else an error.

    ``None`` means :func:`default_workers`.

    Raises
    ------
    InputError
        Not a whole number >= 1, or more than :func:`max_workers` (the message names the option,
        the limit and where it comes from).
    """
    if n_workers is None:
        return default_workers(threads_per_worker)
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise InputError(f"{option} must be a whole number >= 1, got {n_workers!r}")
    if int(threads_per_worker) < 1:
        raise InputError(f"the local cluster needs at least one thread per worker, got {threads_per_worker!r}")
    limit = max_workers(threads_per_worker)
    if n_workers > limit:
        cores, mem = usable_cores(), max_memory_bytes()
        raise InputError(f"{option} {n_workers} is above the limit of {limit} for this machine "
                         f"({cores} usable core(s) at {threads_per_worker} thread(s) per worker, and "
                         f"{format_bytes(WORKER_MEMORY_BYTES)} per worker within the {format_bytes(mem)} "
                         f"memory budget)")
    return n_workers


def parse_scheduler(text, option="--scheduler"):
    """``"local"``, ``"synchronous"`` or a checked scheduler address ``PROTOCOL://HOST:PORT``.

    ``None`` and ``"local"`` mean a local cluster; ``HOST:PORT`` means ``tcp://``; a missing
    port is dask's 8786.

    Raises
    ------
    InputError
        An empty value, an unknown protocol, a malformed host or a port outside 1..65535.
    """
    if text is None:
        return "local"
    s = str(text).strip()
    if s in ("local", "synchronous"):
        return s
    hint = f"give tcp://HOST:PORT, 'synchronous', or leave {option} out for a local cluster"
    if not s:
        raise InputError(f"{option} is empty; {hint}")
    if "://" not in s:
        s = "tcp://" + s
    try:
        parts = urlsplit(s)
        host, port = parts.hostname, parts.port
    except ValueError as exc:
        if "port" in str(exc).lower():
            raise InputError(f"{option} {text!r}: the port must be a number in 1..65535") from None
        raise InputError(f"{option} {text!r} is not a scheduler address ({exc}); {hint}") from None
    if parts.scheme not in _SCHEMES:
        raise InputError(f"{option} {text!r}: unknown protocol {parts.scheme!r} (use "
                         f"{' or '.join(p + '://' for p in _SCHEMES)}); {hint}")
    if not host or parts.path not in ("", "/") or parts.query or parts.fragment or parts.username:
        raise InputError(f"{option} {text!r} is not a scheduler address; {hint}")
    if port == 0:
        raise InputError(f"{option} {text!r}: the port must be a number in 1..65535")
    host = f"[{host}]" if ":" in host else host
    return f"{parts.scheme}://{host}:{port or _DEFAULT_PORT}"


@contextlib.contextmanager
def local_client(n_workers, threads_per_worker=1):
    """A ``distributed.Client`` on a new local cluster of processes, on 127.0.0.1 only.

    The cluster's scratch space (spilled data, locks) is a private temporary folder, removed
    with the cluster when the block ends, whichever way it ends. Ctrl-C and SIGTERM are held
    back while dask is imported and the cluster starts (a signal there would leave a
    half-imported package or a half-built cluster to the interpreter's exit) and take effect
    right after, through the same clean-up.
    """
    n_workers = check_workers(n_workers, threads_per_worker)
    with contextlib.ExitStack() as stack:
        with _signals_deferred():
            import dask  # dask.distributed: ~1 s of import, only for a cluster run
            from distributed import Client, LocalCluster

            scratch = tempfile.mkdtemp(prefix="afmscan-dask-")
            stack.callback(shutil.rmtree, scratch, ignore_errors=True)
            stack.enter_context(dask.config.set({"temporary-directory": scratch}))
            # the dashboard given its loopback address and a free port, written out: without it (or
            # with ":0") dask 2026.11 binds the dashboard to 0.0.0.0 even with host=127.0.0.1; the
            # workers start none (worker_dashboard_address's default)
            cluster = stack.enter_context(LocalCluster(
                dashboard_address="127.0.0.1:0", host=LOOPBACK, n_workers=n_workers,
                threads_per_worker=int(threads_per_worker), processes=True, local_directory=scratch,
                silence_logs=logging.CRITICAL))   # a worker losing the scheduler at a stop is no error
            client = stack.enter_context(Client(cluster))
        yield client


@contextlib.contextmanager
def remote_client(address, timeout_s=CONNECT_TIMEOUT_S, option="--scheduler"):
    """A ``distributed.Client`` on the running scheduler at ``address`` (see :func:`parse_scheduler`).

    Raises
    ------
    InputError
        The scheduler does not answer within ``timeout_s`` (or refuses the connection).
    """
    with _signals_deferred():               # see local_client
        from distributed import Client  # dask.distributed: ~1 s of import, only for a cluster run

    address = parse_scheduler(address, option)
    try:
        client = Client(address, timeout=f"{float(timeout_s)}s")
    except Exception as exc:            # any failure to connect is about the address the user gave
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{option} {address}: cannot reach the dask scheduler within {timeout_s:g} s "
                         f"({first})") from None
    with client:
        yield client


def open_client(scheduler, n_workers=None, threads_per_worker=1):
    """:func:`local_client` for ``"local"`` (or ``None``), else :func:`remote_client` on the address."""
    scheduler = parse_scheduler(scheduler)
    if scheduler == "synchronous":
        raise ValueError("the synchronous scheduler runs in this process, without a client")
    if scheduler == "local":
        return local_client(n_workers, threads_per_worker)
    return remote_client(scheduler)
