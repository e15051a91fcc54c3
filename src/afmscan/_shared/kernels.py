"""The kernel/twin convention in one place: ``_<topic>_kernel.py`` (numba) or ``_<topic>_numpy.py``.

Every numba kernel of afmscan lives in a private module ``_<topic>_kernel.py`` with a plain-numpy
twin ``_<topic>_numpy.py`` beside it, and the public function chooses with ``backend="numba" |
"numpy"`` (docs/architecture.md). :func:`kernel_module` is that choice.
"""

from __future__ import annotations

import importlib

from .validate import check_choice

__all__ = ["BACKENDS", "check_backend", "kernel_module", "kernels_cached"]

#: The backends of every kernel: numba's compiled code and its plain-numpy twin.
BACKENDS = ("numba", "numpy")


def check_backend(backend):
    """Refuse a backend other than :data:`BACKENDS` (one line naming them)."""
    check_choice("backend", backend, BACKENDS)
    return backend


def kernel_module(package, topic, backend, kernel=None):
    """``package._<topic>_kernel`` for ``backend="numba"``, ``package._<topic>_numpy`` for
    ``"numpy"`` (imported on first use, so that the numpy twin never loads numba).

    ``kernel`` names the numba module instead when it is not ``_<topic>_kernel`` (a generated
    one, e.g. ``"_fgm_unrolled"``); the twin is always ``_<topic>_numpy``.

    Examples
    --------
    >>> kernel_module("afmscan.control", "fgm", "numpy").__name__
    'afmscan.control._fgm_numpy'
    """
    if check_backend(backend) == "numba":
        return importlib.import_module(f"{package}.{kernel or f'_{topic}_kernel'}")
    return importlib.import_module(f"{package}._{topic}_numpy")


def _dispatchers(module_names):
    from numba.core.registry import CPUDispatcher  # numba: only when the kernels' cache is checked

    for name in module_names:
        mod = importlib.import_module(name)
        for obj in vars(mod).values():
            # a helper inlined into its callers (inline="always") is compiled only inside them:
            # it never has a cache entry of its own, and the kernels that use it carry it
            if isinstance(obj, CPUDispatcher) and obj.__module__ == name \
                    and obj.targetoptions.get("inline") != "always":
                yield obj


def kernels_cached(module_names):
    """True if every numba kernel of the named kernel modules has a current cache entry.

    Reads numba's cache index of each kernel (``FunctionCache``'s index file, which numba itself
    checks against the source file's time stamp); if numba's private cache API has moved, the
    kernels count as cached, so that nothing is started or announced when in doubt.
    """
    try:
        for disp in _dispatchers(module_names):
            if not disp._cache._cache_file._load_index():
                return False
    except Exception:                # numba's private cache API moved: assume cached
        return True
    return True
