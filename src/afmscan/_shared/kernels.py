"""The kernel/twin convention in one place: ``_<topic>_kernel.py`` (numba) or ``_<topic>_numpy.py``.

Every numba kernel of afmscan lives in a private module ``_<topic>_kernel.py`` with a plain-numpy
twin ``_<topic>_numpy.py`` beside it, and the public function chooses with ``backend="numba" |
"numpy"`` (docs/architecture.md). :func:`kernel_module` is that choice.
"""

from __future__ import annotations

import importlib

from .errors import InputError

__all__ = ["BACKENDS", "check_backend", "kernel_module"]

#: The backends of every kernel: numba's compiled code and its plain-numpy twin.
BACKENDS = ("numba", "numpy")


def check_backend(backend):
    """Refuse a backend other than :data:`BACKENDS` (one line naming them)."""
    if backend not in BACKENDS:
        raise InputError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
    return backend


def kernel_module(package, topic, backend):
    """``package._<topic>_kernel`` for ``backend="numba"``, ``package._<topic>_numpy`` for
    ``"numpy"`` (imported on first use, so that the numpy twin never loads numba)."""
    suffix = "kernel" if check_backend(backend) == "numba" else "numpy"
    return importlib.import_module(f"{package}._{topic}_{suffix}")
