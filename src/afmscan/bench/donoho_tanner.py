"""The Donoho–Tanner ℓ1 phase transition for Gaussian measurements, from the statistical dimension.

For a ``k``-sparse signed signal in ``R^n`` and ``m`` Gaussian measurements, equality-constrained ℓ1
minimisation succeeds with high probability when ``m`` exceeds the statistical dimension of the
ℓ1 descent cone, and fails when ``m`` is below it (Amelunxen, Lotz, McCoy & Tropp 2014). With ``ε = k/n`` that dimension, over ``n``, is

    D(ε) = inf_{τ >= 0}  ε (1 + τ²) + (1 - ε) 2 ∫_τ^∞ (u - τ)² φ(u) du,

and ``2 ∫_τ^∞ (u - τ)² φ(u) du = 2 [(1 + τ²) Q(τ) - τ φ(τ)]`` (``φ`` the standard normal
density, ``Q`` its upper tail). The curve is ``δ = D(ε)``, ``ρ = ε / D(ε)``: the weak threshold
of Donoho & Tanner (the same curve, as Amelunxen et al. note; Donoho, Maleki & Montanari 2009
give it in closed parametric form), e.g. ρ(0.1) = 0.189, ρ(0.5) = 0.386.

References
----------
.. [1] D. Amelunxen, M. Lotz, M. B. McCoy and J. A. Tropp, "Living on the edge: phase transitions
   in convex programs with random data", Information and Inference 3(3), 224-294, 2014.
.. [2] D. L. Donoho and J. Tanner, "Counting faces of randomly projected polytopes when the
   projection radically lowers dimension", J. Amer. Math. Soc. 22(1), 1-53, 2009.
.. [3] D. L. Donoho, A. Maleki and A. Montanari, "Message-passing algorithms for compressed
   sensing", PNAS 106(45), 18914-18919, 2009.
"""

from __future__ import annotations

import math

import numpy as np

from .._shared.errors import InputError
from scipy.optimize import brentq, minimize_scalar

__all__ = ["statistical_dimension", "dt_rho", "dt_curve"]

_SQRT2 = math.sqrt(2.0)


def _objective(tau, eps):
    q = 0.5 * math.erfc(tau / _SQRT2)
    phi = math.exp(-0.5 * tau * tau) / math.sqrt(2.0 * math.pi)
    return eps * (1.0 + tau * tau) + (1.0 - eps) * 2.0 * ((1.0 + tau * tau) * q - tau * phi)


def statistical_dimension(eps):
    """``D(ε)``: the ℓ1 descent cone's statistical dimension over ``n`` at sparsity ``ε = k/n``.

    Parameters
    ----------
    eps : float
        In [0, 1].

    Returns
    -------
    float
        In [0, 1]; ``D(0) = 0``, ``D(1) = 1``.

    Examples
    --------
    >>> round(statistical_dimension(0.1), 4), statistical_dimension(1.0)
    (0.3288, 1.0)
    """
    eps = float(eps)
    if not (0.0 <= eps <= 1.0):
        raise InputError(f"eps must be in [0, 1], got {eps!r}")
    if eps in (0.0, 1.0):
        return eps
    # the objective is convex in τ; its minimiser lies below 10 for every ε >= 1e-20
    r = minimize_scalar(_objective, bounds=(0.0, 10.0), args=(eps,), method="bounded",
                        options={"xatol": 1e-12})
    return float(min(r.fun, _objective(0.0, eps)))


def dt_rho(delta):
    """The weak ℓ1 threshold ``ρ(δ)``: ``ε / δ`` for the ``ε`` with ``D(ε) = δ``.

    Parameters
    ----------
    delta : float
        Undersampling ratio ``m/n`` in (0, 1).

    Returns
    -------
    float

    Examples
    --------
    >>> round(dt_rho(0.5), 3)        # Donoho & Tanner's weak threshold rho_W(0.5) = 0.385
    0.386
    """
    delta = float(delta)
    if not (0.0 < delta < 1.0):
        raise InputError(f"delta must be in (0, 1), got {delta!r}")
    eps = brentq(lambda e: statistical_dimension(e) - delta, 1e-15, 1.0 - 1e-15, xtol=1e-14)
    return eps / delta


def dt_curve(deltas):
    """``ρ(δ)`` at each ``δ`` of ``deltas`` (an array).

    Examples
    --------
    >>> dt_curve([0.1, 0.9]).round(3)
    array([0.189, 0.678])
    """
    return np.array([dt_rho(d) for d in np.asarray(deltas, float).ravel()])
