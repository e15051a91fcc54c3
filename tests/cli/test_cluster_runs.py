"""Runs on a local dask cluster (``compare``, ``tune``): every socket of the process tree on
127.0.0.0/8 (the dashboard listened on 0.0.0.0), no ``dask-scratch-space/`` left in TMPDIR,
a clean stop on SIGTERM; and ``--workers`` / ``--scheduler`` refused before anything starts.

The socket check reads the listening sockets of afmscan and all its children (psutil) many
times while the run is going, as ``tests/cli/test_view_cmd.py`` does for the Rerun viewer.
"""

import ipaddress
import os
import signal
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest
from click.testing import CliRunner

from afmscan._shared.cluster import max_workers
from afmscan.cli import main

LOOPBACK = ipaddress.ip_network("127.0.0.0/8")


@pytest.fixture
def specimen(tmp_path):
    path = tmp_path / "z.npy"
    np.save(path, np.random.default_rng(0).normal(size=(24, 24)) * 1e-9)
    return path


def _commands(tmp_path, specimen):
    cache = ["--cache", str(tmp_path / "cache"), "--quiet", "--workers", "1"]
    return {"compare": ["compare", str(specimen), "--size", "1um", "--patterns", "lines", "--fractions", "0.3",
                        "--line-rates", "6Hz", "--out", str(tmp_path / "out"), *cache],
            "tune": ["tune", "--weighting", "output", "--horizons", "6", "--weights", "0.5", "--duration", "8ms",
                     *cache]}


def _start(tmp_path, args):
    tmp = tmp_path / "tmpdir"                     # a fresh TMPDIR: whatever the run leaves there shows
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp), "AFMSCAN_CACHE_DIR": str(tmp_path / "arrays")}
    proc = subprocess.Popen([sys.executable, "-c", "from afmscan.cli import main; main()", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    return proc, tmp


def _listening(pid):
    """``{(pid, ip, port)}`` listening in the process ``pid`` and all its children (gone ones skipped)."""
    try:
        root = psutil.Process(pid)
        procs = [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return set()
    socks = set()
    for p in procs:
        try:
            socks |= {(p.pid, c.laddr.ip, c.laddr.port) for c in p.net_connections(kind="inet")
                      if c.status == psutil.CONN_LISTEN}
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return socks


def _watch(proc, until=None, timeout_s=120):
    """Listening sockets seen while ``proc`` runs (until it ends, or ``until(seen)`` holds)."""
    seen, t0 = set(), time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < timeout_s:
        seen |= _listening(proc.pid)
        if until is not None and until(seen):
            break
        time.sleep(0.25)
    return seen


def _cluster_up(pid):
    """Some child of ``pid`` (a worker) listens: the scheduler, its dashboard and a worker are up."""
    return lambda seen: any(p != pid for p, _, _ in seen) and sum(p == pid for p, _, _ in seen) >= 2


def _off_loopback(seen):
    return [s for s in seen if ipaddress.ip_address(s[1]) not in LOOPBACK]


def test_tune_on_a_local_cluster_listens_on_loopback_only_and_leaves_no_scratch(tmp_path, specimen):
    proc, tmp = _start(tmp_path, _commands(tmp_path, specimen)["tune"])
    seen = _watch(proc)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert _cluster_up(proc.pid)(seen), seen          # the cluster really ran (scheduler, dashboard, worker)
    assert not _off_loopback(seen), seen
    assert os.listdir(tmp) == []                      # no dask-scratch-space/, no afmscan-dask-*/


def test_compare_on_a_local_cluster_listens_on_loopback_only_and_stops_cleanly_on_sigterm(tmp_path, specimen):
    proc, tmp = _start(tmp_path, _commands(tmp_path, specimen)["compare"])
    try:
        seen = _watch(proc, until=_cluster_up(proc.pid))
        assert _cluster_up(proc.pid)(seen), (seen, proc.poll())
        time.sleep(0.5)
        seen |= _listening(proc.pid)
        assert not _off_loopback(seen), seen
        children = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == [err.strip()] and "terminated" in err and "internal error" not in err, err
    gone, alive = psutil.wait_procs(children, timeout=10)
    assert not alive, alive                           # no worker outlives the run
    assert os.listdir(tmp) == []                      # no dask-scratch-space/, no afmscan-dask-*/
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["compare", "tune", "bench recon"])
def test_workers_beyond_the_cores_or_memory_are_refused_up_front(tmp_path, specimen, command):
    args = {"compare": _commands(tmp_path, specimen)["compare"][:-2],
            "tune": _commands(tmp_path, specimen)["tune"][:-2],
            "bench recon": ["bench", "recon", "--images", str(specimen), "--out", str(tmp_path / "out")]}[command]
    limit = max_workers()
    for n in (limit + 1, 1000):
        r = CliRunner().invoke(main, [*args, "--workers", str(n)])
        assert r.exit_code == 2, r.output
        line = r.stderr.strip()
        assert "\n" not in line and "--workers" in line and f"limit of {limit}" in line, line
    r = CliRunner().invoke(main, ["--max-memory", "600MiB", *args, "--workers", "2"])     # one worker's worth
    assert r.exit_code == 2 and "limit of 1" in r.stderr and "memory budget" in r.stderr, r.output
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


@pytest.mark.parametrize("address, word", [("bogus://x", "unknown protocol"), ("tcp://[::1", "not a scheduler address"),
                                           ("tcp://127.0.0.1:99999", "1..65535"), ("", "empty")])
def test_a_malformed_scheduler_is_one_line_exit_2(tmp_path, specimen, address, word):
    for args in _commands(tmp_path, specimen).values():
        r = CliRunner().invoke(main, [*args[:-2], "--scheduler", address])
        assert r.exit_code == 2, r.output
        line = r.stderr.strip()
        assert "\n" not in line and "--scheduler" in line and word in line, line


def test_an_unreachable_scheduler_is_refused_within_the_timeout():
    from afmscan._shared import cluster
    from afmscan._shared.errors import InputError

    import socket

    with socket.socket() as s:                        # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(InputError, match=f"--scheduler tcp://127.0.0.1:{port}: cannot reach"):
        with cluster.remote_client(f"127.0.0.1:{port}", timeout_s=1.0):
            pass
    assert time.monotonic() - t0 < 10
