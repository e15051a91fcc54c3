"""The exceptions afmscan raises on purpose (after python-control's typed ``mateqn`` errors).

:class:`InputError` is the one exception that means "the user's input is wrong": a bad
option value, an unreadable or hostile file, a request over a budget. The command line
turns it (and file-system errors) into one line on stderr and exit status 2; any other
exception is a bug, reported as an internal error with exit status 1.

It derives from :class:`ValueError`, so library callers that catch ``ValueError`` at an
argument check keep working.
"""

from __future__ import annotations

__all__ = ["InputError", "ResourceLimitError"]


class InputError(ValueError):
    """The input (an argument, an option, a file) is invalid; the message says which and why."""


class ResourceLimitError(InputError):
    """A request would need more memory or time than the documented budget allows."""
