"""The cluster rules: --workers bounded by the cores and the memory budget, --scheduler checked."""

import pytest

from afmscan._shared import cluster
from afmscan._shared.errors import InputError


@pytest.mark.parametrize("text, expect", [(None, "local"), ("local", "local"), ("synchronous", "synchronous"),
                                          ("host:8786", "tcp://host:8786"), ("tcp://10.0.0.2", "tcp://10.0.0.2:8786"),
                                          ("tls://[::1]:9000", "tls://[::1]:9000"), (" 127.0.0.1:1 ", "tcp://127.0.0.1:1")])
def test_scheduler_addresses_are_normalised(text, expect):
    assert cluster.parse_scheduler(text) == expect


@pytest.mark.parametrize("text", ["bogus://x", "tcp://[::1", "tcp://h:99999", "tcp://h:0", "tcp://h:x", "", "   ",
                                  "tcp://", "tcp://h:1/path", "tcp://u@h:1", "inproc://x"])
def test_malformed_schedulers_are_refused(text):
    with pytest.raises(InputError, match="--scheduler"):
        cluster.parse_scheduler(text)


def test_workers_are_bounded_by_the_cores_and_the_memory_budget(monkeypatch):
    monkeypatch.setattr(cluster, "usable_cores", lambda: 8)
    monkeypatch.setenv("AFMSCAN_MAX_MEMORY", "4GiB")
    assert cluster.max_workers() == 8 and cluster.max_workers(threads_per_worker=3) == 2
    assert cluster.check_workers(8) == 8 and cluster.check_workers(None) == cluster.DEFAULT_WORKERS
    with pytest.raises(InputError, match=r"--workers 9 is above the limit of 8 .*8 usable core"):
        cluster.check_workers(9)
    monkeypatch.setenv("AFMSCAN_MAX_MEMORY", str(3 * cluster.WORKER_MEMORY_BYTES))    # room for 3 workers
    assert cluster.max_workers() == 3
    with pytest.raises(InputError, match="limit of 3"):
        cluster.check_workers(4)
    monkeypatch.setattr(cluster, "usable_cores", lambda: 1)                          # a one-core machine
    assert cluster.check_workers(None) == 1                                          # the default shrinks
    for bad in (0, -2, 1.5, True, "2"):
        with pytest.raises(InputError, match="whole number"):
            cluster.check_workers(bad)


def test_usable_cores_follow_the_affinity():
    import os

    expect = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert cluster.usable_cores() == expect
