"""Write every sample's QP of a closed-loop run in the paper's MIMO coordinates.

The file (``afmscan step --save-qp FILE.npz``) holds what an outside tool needs to
re-solve each QP ``1/2 U'HU + (Phi xi_e)'U, |U| <= du_max`` exactly and to replay
Algorithm 1 with ``f = Phi xi_e / L``:

===============  =================================================================
key              meaning
===============  =================================================================
``H``            (N m, N m) Hessian of eq. (6); decision vector ordered by time,
                 ``U = [du_x(0), du_y(0), du_x(1), ...]``
``Phi``          (N m, 50) linear term matrix; state ordered as eq. (3c)
``du_max``       box bound, control V per sample
``J_max``        FGM iterations; ``L``, ``mu``, ``beta``: Algorithm 1's constants
``xi_e``         (n_samples, 50) error state of each sample
``U0``           (n_samples, N m) initial iterate (warm start) the FGM used
``U``            (n_samples, N m) the FGM's solution
``t_s``          (n_samples,) time of each sample
``q_preview``    (n_samples, N m) only for a run with reference preview: the term
                 ``-Psi delta`` added to the linear term (``Phi xi_e + q_preview``)
===============  =================================================================
"""

from __future__ import annotations

import os

import numpy as np

from .._shared.errors import InputError
from .._shared.fileio import atomic_open

__all__ = ["save_qp_log", "qp_log_arrays"]


def qp_log_arrays(controller, result):
    """Map a run's per-axis QP log to the MIMO ordering (see module docstring)."""
    if result.qp is None:
        raise InputError("the run was simulated without log_qp=True")
    H, Phi, index = controller.mimo_qp()
    n = len(result.t_s)
    m = len(controller.axes)
    N = controller.config.horizon
    xi_e = np.zeros((n, Phi.shape[1]))
    U0 = np.zeros((n, N * m))
    U = np.zeros((n, N * m))
    for k, a in enumerate(controller.axes):
        xi_e[:, index[k]] = result.qp["xi"][:, k, :a.n_states]
        U0[:, k::m] = result.qp["U0"][:, k]
        U[:, k::m] = result.qp["U"][:, k]
    f = controller.axes[0].fgm
    out = {"H": H, "Phi": Phi, "du_max": np.array(controller.model.du_max_V),
           "J_max": np.array(controller.config.J_max), "L": np.array(f.L), "mu": np.array(f.mu),
           "beta": np.array(f.beta), "xi_e": xi_e, "U0": U0, "U": U, "t_s": result.t_s}
    if "delta" in result.qp:         # a run with preview: the linear term is Phi xi_e + q_preview
        qp = np.zeros((n, N * m))
        for k, a in enumerate(controller.axes):
            qp[:, k::m] = -result.qp["delta"][:, k] @ np.asarray(a.Psi).T
        out["q_preview"] = qp
    return out


def save_qp_log(path, controller, result, overwrite=False):
    """Write :func:`qp_log_arrays` to ``path`` (``.npz``), atomically."""
    path = os.fspath(path)
    if not path.endswith(".npz"):
        raise InputError(f"the QP log is an .npz file, got {path!r}")
    if result.kind != "mpc":
        raise InputError("--save-qp needs the MPC controller (the linear law solves no QP)")
    arrays = qp_log_arrays(controller, result)
    with atomic_open(path, "wb", overwrite=overwrite) as fh:
        np.savez(fh, **arrays)
