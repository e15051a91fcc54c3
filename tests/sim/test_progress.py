"""A first run's progress bar says what compiles instead of an ETA of hours."""

import time

from afmscan.sim import progress


def test_a_cold_bar_says_it_compiles_then_counts_from_its_first_update(monkeypatch, capsys):
    monkeypatch.setattr(progress, "kernels_cached", lambda mods: False)
    bar = progress.scan_bar(500, "scan", "target")
    bar.refresh()
    first = capsys.readouterr().err
    assert "scan: compiling kernels, once, ~5 s" in first
    assert "it/s" not in first and "target/s" not in first and "<" not in first     # no rate, no ETA
    time.sleep(0.2)                       # the "compile"
    bar.update(1)
    bar.update(1)
    bar.refresh()
    later = capsys.readouterr().err.split("\r")[-1]
    assert "compiling" not in later and "2/500" in later
    # the clock restarted at the first update: elapsed is 00:00, not the compile's time
    assert bar.format_dict["elapsed"] < 0.2
    bar.close()


def test_a_warm_bar_is_the_plain_one(monkeypatch, capsys):
    monkeypatch.setattr(progress, "kernels_cached", lambda mods: True)
    bar = progress.scan_bar(10, "raster", "line")
    bar.update(3)
    bar.refresh()
    assert "compiling" not in capsys.readouterr().err
    bar.close()
