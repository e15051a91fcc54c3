"""Where real maps sit on the phase diagram: their DCT compressibility.

A map of ``n`` pixels whose best ``k``-term 2-D DCT approximation (the ``k`` largest
orthonormal coefficients kept, the others zero) first reaches a PSNR target (default
30 dB, peak = the levelled map's range) behaves like a ``k``-sparse image to that accuracy:
at the undersampling ratio δ it sits at ``ρ = (k / n) / δ``, a hyperbola on the (δ, ρ) axes.
Where that hyperbola crosses a method's 50 % curve is the smallest fraction from which the
method recovers the map to about the target; against the Donoho–Tanner curve that fraction is
``δ = D(k/n)`` (:func:`afmscan.bench.donoho_tanner.statistical_dimension`).
"""

from __future__ import annotations

import numpy as np
from ..io.level import level
from ..io.read import read_specimen
from ..recon.operators import dct2
from .donoho_tanner import statistical_dimension
import os

__all__ = ["best_k_terms", "map_compressibility", "maps_compressibility"]

#: Default PSNR target of the k-term approximation.
DEFAULT_PSNR_DB = 30.0


def best_k_terms(z, psnr_db=DEFAULT_PSNR_DB):
    """The smallest ``k`` whose best ``k``-term DCT approximation of ``z`` reaches ``psnr_db``.

    Parameters
    ----------
    z : ndarray of float, shape (rows, cols)
        Levelled heights.
    psnr_db : float
        Target PSNR, peak = ``ptp(z)``.

    Returns
    -------
    int
        ``k`` in ``[1, z.size]``.

    Examples
    --------
    >>> from afmscan.recon.operators import idct2
    >>> c = np.zeros((16, 16)); c[0, 1], c[2, 3] = 1.0, 0.5
    >>> best_k_terms(idct2(c), psnr_db=60.0)
    2
    """
    c2 = np.sort((dct2(np.asarray(z, np.float64)) ** 2).ravel())[::-1]
    total = float(c2.sum())
    tail = np.maximum(total - np.cumsum(c2), 0.0)      # error energy of the best k-term approximation
    peak = float(np.ptp(z))
    allowed = z.size * peak * peak / 10.0 ** (psnr_db / 10.0)
    ok = np.flatnonzero(tail <= allowed)
    return int(ok[0] + 1) if ok.size else int(z.size)


def map_compressibility(path, psnr_db=DEFAULT_PSNR_DB):
    """The compressibility of one map (read with :func:`afmscan.io.read.read_specimen`, levelled
    with :func:`afmscan.io.level.level`).

    Returns
    -------
    dict
        ``name``, ``shape``, ``k``, ``eps`` (``k / n``), ``psnr_db`` and ``delta_dt``: the δ at which
        the map's hyperbola meets the Donoho–Tanner curve.
    """
    spec = read_specimen(path)
    z = level(np.asarray(spec.z_m, np.float64))
    k = best_k_terms(z, psnr_db)
    eps = k / z.size
    return {"name": _name(path), "path": str(path), "shape": list(z.shape), "k": k, "eps": eps,
            "psnr_db": float(psnr_db), "delta_dt": statistical_dimension(eps)}


def maps_compressibility(paths, psnr_db=DEFAULT_PSNR_DB):
    """:func:`map_compressibility` of every map in ``paths`` (a list of files), by name."""
    return [map_compressibility(p, psnr_db) for p in paths]


def _name(path):
    stem = os.path.splitext(os.path.basename(os.fspath(path)))[0]
    for suffix in ("_topo_fwd_m", "_height_m", "_fwd_m", "_m"):
        if stem.endswith(suffix):
            return stem[: -len(suffix)]
    return stem
