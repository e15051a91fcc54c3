"""The sweep runner's result cache: an entry that is not a sane regular file is refused, not read."""

import pytest

from afmscan._shared.errors import InputError
from afmscan._shared.sweeps import SweepRunner


def _double(case):
    return {"y": 2 * case["x"]}


def test_a_bad_cache_entry_is_ignored_with_a_warning_and_recomputed(tmp_path, bad_entry, within, caplog):
    kind, plant = bad_entry
    runner = SweepRunner(tmp_path / "c", "synchronous", progress=False)
    assert runner(_double, [{"x": 1}, {"x": 2}]) == [{"y": 2}, {"y": 4}]
    entries = sorted((tmp_path / "c" / "sweeps").iterdir())
    assert len(entries) == 2
    plant(entries[0])
    with caplog.at_level("WARNING", logger="afmscan.cache"):
        assert within(10, runner, _double, [{"x": 1}, {"x": 2}]) == [{"y": 2}, {"y": 4}]
    assert runner.last_stats["computed"] == 1 and runner.last_stats["cached"] == 1
    refused = [r.getMessage() for r in caplog.records if "ignoring the cache entry" in r.getMessage()]
    assert len(refused) == 1 and str(entries[0]) in refused[0], caplog.text
    if kind == "huge-sparse":              # a regular file: the fresh result replaced it
        assert entries[0].stat().st_size < 1 << 20
        runner(_double, [{"x": 1}, {"x": 2}])
        assert runner.last_stats["cached"] == 2
    else:                                  # left alone, the result just not cached
        assert "not cached" in caplog.text and not (entries[0].is_file() and not entries[0].is_symlink())


@pytest.mark.parametrize("workers", [0, 100000, -1])
def test_workers_beyond_the_machine_are_refused_before_anything_starts(tmp_path, workers):
    with pytest.raises(InputError, match="--workers"):
        SweepRunner(tmp_path / "c", n_workers=workers)
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("address", ["bogus://x", "tcp://[::1", "tcp://host:99999", "", "tcp://", "tcp://h:0"])
def test_a_malformed_scheduler_is_refused_before_use(tmp_path, address):
    with pytest.raises(InputError, match="--scheduler"):
        SweepRunner(tmp_path / "c", address)
