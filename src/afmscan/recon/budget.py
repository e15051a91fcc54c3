"""What a reconstruction of a given grid costs, checked against the budget before it runs.

Measured here (shared 2-core machine, one thread, 10 % random samples) with
:func:`afmscan.recon.api.reconstruct`: 2-9 us per pixel for the compressed-sensing methods at
128^2-256^2 (15 us per pixel for ``wbp`` at 4096^2: growing about as pixels^0.3), 1.3-2 us for
``linear``, 34-46 us for ``biharmonic`` and growing about as pixels^0.5; peak memory 50-90 bytes
per pixel (700 for ``biharmonic``). The constants round these up.

:func:`afmscan.recon.api.reconstruct` calls :func:`check_recon_budget` before it starts.
``auto`` fits several candidates and refits the winner: about 3x a single method (1.0-1.5 s CPU
at 512^2 measured here, peak 260-280 bytes per pixel); ``tps`` (thin plate, multigrid conjugate
gradients) is faster than the CS methods (0.3 s at 512^2) but off the grid keeps a 3 x 3
stencil of ``A^T A`` per pixel: peak 270 bytes per pixel (160 on the grid). ``gmrf`` (a
marginal-likelihood fit on a 96² window, about 2 s whatever the size, the posterior mean and 20
perturbed solves) took 3.7 s at 256² and 4.9-5.7 s at 512² here, busy (10 % samples); peak
560 bytes per pixel at 256² (the window's LU), 70 at 512². On the 10 % μ-paths of the
512² CS-20NG raster (where the fitted smoothing is raised twice before its CG converges, see
:mod:`.gmrf`) 10-11 s alone and 25 s inside ``afmscan image`` beside the raster threads (the
entry's estimate at 512²: 32 s); ``afmscan reconstruct --method gmrf`` fits twice (the held-out
calibration) and checks ``repeats=2``.
"""

from __future__ import annotations

from .._shared.budget import check_budget

__all__ = ["check_recon_budget", "recon_seconds"]

_REF_PX = 256 * 256
#: method -> (seconds per pixel at 256^2, growth exponent over 256^2, bytes per pixel)
_COST = {"linear": (3e-6, 0.3, 150), "biharmonic": (6e-5, 0.5, 1000), "auto": (3.6e-5, 0.3, 600),
         "tps": (1.2e-5, 0.3, 400), "gmrf": (8e-5, 0.3, 700)}
_CS = (1.2e-5, 0.3, 200)


def recon_seconds(shape, method, repeats=1):
    """Budgeted CPU seconds of ``repeats`` reconstructions of ``shape`` by ``method`` (the
    estimate :func:`check_recon_budget` checks).

    Examples
    --------
    >>> round(recon_seconds((256, 256), "tps"), 2)
    0.79
    """
    rows, cols = (int(v) for v in shape)
    px = float(rows) * cols
    c, e, _ = _COST.get(method, _CS)
    return px * c * max(1.0, px / _REF_PX) ** e * max(1, int(repeats))


def check_recon_budget(shape, method, what=None, repeats=1):
    """Refuse a reconstruction of ``shape`` by ``method`` over the memory or time budget.

    ``repeats``: how many such reconstructions run one after the other (time only; e.g. 2 for
    a fit and its held-out refit)."""
    rows, cols = (int(v) for v in shape)
    b = _COST.get(method, _CS)[2]
    check_budget(float(rows) * cols * b, recon_seconds((rows, cols), method, repeats),
                 what or f"a {method} reconstruction of {rows} x {cols} px")
