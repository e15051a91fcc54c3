"""Issue 29's structure: no import cycle inside a package (research/structure_counts.py counts them)."""

import importlib.util
import pathlib

import pytest

pytest.importorskip("grimp")

_PATH = pathlib.Path(__file__).resolve().parents[1] / "research" / "structure_counts.py"
_spec = importlib.util.spec_from_file_location("structure_counts", _PATH)
counts = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(counts)

def test_no_import_cycle_inside_a_package():
    cycles = counts.cycles_by_package()
    assert cycles == {}


def test_the_per_package_contracts_are_the_current_layering():
    """pyproject.toml holds one layers contract per package; regenerate them with
    ``python research/structure_counts.py --contracts`` when modules are added or moved."""
    text = (_PATH.parents[1] / "pyproject.toml").read_text(encoding="utf-8")
    for p in counts.CONTRACT_PACKAGES:
        assert f'containers = ["afmscan.{p}"]' in text, p
    # every module of every package is in its contract: a new module cannot slip past it
    assert counts.contracts_toml().strip() in text
