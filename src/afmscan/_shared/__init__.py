"""Helpers every package uses: the input error, argument checks, the atomic writer, JSON.

Nothing here imports another afmscan package (the bottom layer, beside :mod:`afmscan.units`).
"""
from .errors import InputError, ResourceLimitError

__all__ = ["InputError", "ResourceLimitError"]
