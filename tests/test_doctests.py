"""Every docstring Example in the package, run as a doctest (issue 29: the package faces and
the public functions' Examples are part of the suite, not decoration)."""

import doctest
import importlib
import pkgutil

import pytest

import afmscan

MODULES = sorted(m.name for m in pkgutil.walk_packages(afmscan.__path__, "afmscan."))


def test_every_module_is_walked():
    # a package whose __init__ fails to import would hide its modules from the walk
    assert {"afmscan.recon.auto", "afmscan.imaging.config", "afmscan.control.fgm_data", "afmscan.io.read"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_examples(name):
    res = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
                          report=False)
    assert res.failed == 0, f"{name}: {res.failed} of {res.attempted} examples failed"


def test_the_examples_are_many():
    # the public functions carry Examples (about 220 today): far fewer means they were dropped
    import pathlib

    root = pathlib.Path(afmscan.__file__).parent
    assert sum(p.read_text(encoding="utf-8").count(">>> ") for p in root.rglob("*.py")) >= 200
