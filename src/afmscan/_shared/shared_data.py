"""Where the project's reference data lives: ``../shared/data`` beside the checkout (never shipped).

One rule for every benchmark that reads it: the folder ``shared/data`` next to the working
directory's parent (``../shared/data``), else next to the repository's root; a fresh clone
without it gets None and the caller says what to pass instead.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["shared_data_path"]

_REPO = Path(__file__).resolve().parents[3]


def shared_data_path(*parts, kind="any"):
    """``shared/data/<parts>`` if it exists (``kind``: "file", "dir" or "any"), else None.

    Examples
    --------
    >>> shared_data_path("no-such-file-here.json") is None
    True
    """
    rel = Path("shared", "data", *parts)
    for base in (Path.cwd().parent, _REPO.parent, _REPO):
        p = (base / rel).resolve()
        if (kind == "file" and p.is_file()) or (kind == "dir" and p.is_dir()) or (kind == "any" and p.exists()):
            return p
    return None
