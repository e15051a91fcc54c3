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


#: recon/path_offsets.py is being reworked on another branch of issue 29 (its function-level imports
#: get their reasons, or go, there); every other module's must carry one now
_REASON_PENDING = ()


def test_function_level_imports_are_few_and_each_says_why():
    """Fewer than 60 imports inside functions in src/, each with a one-line reason comment (an
    optional or heavy dependency, a numba kernel, the early warm-up's order) on or above it."""
    found = counts.function_level_imports()
    assert len(found) < 60, len(found)
    bare = [f"{f}:{line} {mod}" for f, line, mod in counts.imports_without_reason() if f not in _REASON_PENDING]
    assert bare == []


def test_the_reason_check_tells_a_reason_from_a_bare_import():
    lines = ["def f():", "    import a", "    # heavy: only for f", "    import b", "    import c",
             "    x = 1", "    import d  # noqa: F401", "    import e  # optional: the formats extra"]
    # b has the comment above; c shares it (a run of imports); d's noqa is no reason
    assert [counts._has_reason(lines, n) for n in (2, 4, 5, 7, 8)] == [False, True, True, False, True]


@pytest.mark.parametrize("package", ["_shared", "stage", "plan", "control", "sim", "recon", "io", "export", "imaging"])
def test_each_package_face_exports_its_names(package):
    """A package's ``__all__`` is what it exports (issue 29: the names its docstring promises)."""
    import importlib

    mod = importlib.import_module(f"afmscan.{package}")
    names = getattr(mod, "__all__", ())
    assert names, f"afmscan.{package} exports nothing"
    assert [n for n in names if getattr(mod, n, None) is None] == []
