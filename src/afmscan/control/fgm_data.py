"""What Algorithm 1 precomputes for a Hessian: :class:`FGMData` (below the FGM and its numpy twin).

Examples
--------
>>> import numpy as np
>>> d = FGMData(np.eye(2) * 0.5, 0.5, 0.0, 2.0, 2.0)
>>> d.kappa
1.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FGMData"]


@dataclass(frozen=True)
class FGMData:
    """What Algorithm 1 precomputes offline for a Hessian ``H``.

    Attributes
    ----------
    M : ndarray
        ``I - H / L``.
    inv_L : float
        ``1 / L``.
    beta : float
        Fixed momentum ``(sqrt(L) - sqrt(mu)) / (sqrt(L) + sqrt(mu))``.
    L, mu : float
        Largest and smallest eigenvalue of ``H`` (or bounds on them).
    """

    M: np.ndarray
    inv_L: float
    beta: float
    L: float
    mu: float

    @property
    def kappa(self):
        return self.L / self.mu
