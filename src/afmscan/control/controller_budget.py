"""What designing an MPC of horizon N costs, checked against the budget before the design.

Measured here (shared 2-core machine, numpy/scipy with one thread) for the 28-state NPXY100A:
the peak memory of :func:`afmscan.control.design_controller` is about 6.6 kB x N^2 for
N = 50..200 (the condensed matrices and their factorisations), i.e. 236 B x states x N^2, and
its time grows like N^3 (0.4-1.6 us x N^3). The estimate below rounds both up.

:func:`afmscan.control.mpc.design_controller_with_weights` (so every design) calls
:func:`check_controller_budget` first; sweeps also call it for every horizon before they start.
"""

from __future__ import annotations

from .._shared.budget import check_budget

__all__ = ["check_controller_budget", "BYTES_PER_STATE_N2", "SECONDS_PER_STATE_N3"]

#: peak bytes per model state and per horizon squared (measured 236, rounded up)
BYTES_PER_STATE_N2 = 260
#: seconds per model state and per horizon cubed (measured up to 1.6e-6 / 28 states, rounded up)
SECONDS_PER_STATE_N3 = 8e-8


def check_controller_budget(model, horizon, what=None):
    """Refuse a horizon whose condensed MPC would not fit the memory or time budget.

    Parameters
    ----------
    model : StageModel
    horizon : int
    what : str, optional
        The request, for the message (default ``"--horizon N"``).
    """
    n = sum(a.A.shape[0] for a in model.axes)
    N = float(horizon)
    check_budget(BYTES_PER_STATE_N2 * n * N * N, SECONDS_PER_STATE_N3 * n * N ** 3,
                 what or f"--horizon {horizon} ({n}-state model)")
