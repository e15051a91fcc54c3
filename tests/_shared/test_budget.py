"""The one memory/time budget: parsing, the environment, the command-line options, the message."""

import pytest
from click.testing import CliRunner

from afmscan._shared import budget
from afmscan._shared.errors import InputError, ResourceLimitError


def test_parse_sizes_and_durations():
    assert budget.parse_bytes("8GiB") == 8 << 30
    assert budget.parse_bytes("500MB") == 500_000_000
    assert budget.parse_bytes("1024") == 1024
    assert budget.parse_seconds("2h") == 7200 and budget.parse_seconds("90s") == 90
    assert budget.parse_seconds("30min") == 1800
    for bad in ("-1GiB", "0", "inf", "8 parsecs", "lots"):
        with pytest.raises(InputError):
            budget.parse_bytes(bad)
    with pytest.raises(InputError):
        budget.parse_seconds("1e999s")


def test_defaults_and_environment(monkeypatch):
    monkeypatch.delenv(budget.MEMORY_ENV, raising=False)
    monkeypatch.delenv(budget.TIME_ENV, raising=False)
    assert budget.max_memory_bytes() == 4 << 30 and budget.max_seconds() == 3600
    monkeypatch.setenv(budget.MEMORY_ENV, "1MiB")
    monkeypatch.setenv(budget.TIME_ENV, "2s")
    assert budget.max_memory_bytes() == 1 << 20 and budget.max_seconds() == 2
    budget.check_budget(1 << 20, 2, "exactly the limit")          # at the limit: accepted
    with pytest.raises(ResourceLimitError, match=r"^x would need about 2 MiB of memory, above the budget of 1 MiB"):
        budget.check_budget(2 << 20, 0, "x")
    with pytest.raises(ResourceLimitError, match=r"would take about 3 s, above the time budget of 2 s"):
        budget.check_budget(0, 3, "x")
    for bad in (float("inf"), float("nan")):
        with pytest.raises(ResourceLimitError):
            budget.check_budget(bad, 0, "x")


def test_command_line_options_set_the_budget_for_one_run_only(monkeypatch):
    from afmscan.cli import main

    monkeypatch.delenv(budget.MEMORY_ENV, raising=False)
    r = CliRunner().invoke(main, ["--max-memory", "1MiB", "step", "--duration", "1s"])
    assert r.exit_code == 2 and "budget of 1 MiB" in r.stderr and "--max-memory" in r.stderr
    assert budget.MEMORY_ENV not in __import__("os").environ
    r = CliRunner().invoke(main, ["--max-memory", "lots", "model"])
    assert r.exit_code == 2 and "--max-memory" in r.stderr
