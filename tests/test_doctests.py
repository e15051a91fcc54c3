"""The docstring Examples of the modules issue 29 added or moved, run as doctests."""

import doctest
import importlib

import pytest

MODULES = ["afmscan._shared.validate", "afmscan._shared.sweeps", "afmscan._shared.kernels", "afmscan.io.level",
           "afmscan.stage.model", "afmscan.stage.npxy100a", "afmscan.control.fgm_data", "afmscan.recon.methods",
           "afmscan.viz._lazy"]


@pytest.mark.parametrize("name", MODULES)
def test_examples(name):
    res = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert res.attempted > 0 and res.failed == 0
