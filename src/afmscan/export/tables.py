"""The numbers an exported controller is made of, gathered from a controller design.

:func:`controller_tables` takes a :class:`~afmscan.control.mpc.StageController` (any tuning:
``design_controller``, ``design_controller_with_weights``) apart into what one closed-loop
sample needs, per axis, in the layout the generated C uses; :func:`tables_document` is the
same numbers as a JSON-ready dict (``tables.json``), with the paper's single MIMO QP beside
them for designs that follow Fig. 3 (24 MACs).

Orderings are those of ``afmscan step --save-qp`` (:mod:`afmscan.sim.qp_log`):

* ``xi`` (``NX``): the plant states of eq. (3c), axis after axis (each axis' own ``n_i``
  states, then its ``n_d`` delay-register entries, oldest first), then ``u(k-1)`` of each
  axis; ``xi_index[a]`` lists where axis ``a``'s incremental state sits in it;
* ``U`` (``NU = N m``): ordered by time, ``[du_x(0), du_y(0), du_x(1), ...]``, so axis ``a``'s
  move ``i`` is ``U[i m + a]``.

Per axis (``n`` own states, ``nd`` delay samples, ``nt = n + nd + 1``, ``ne = n + 1``): the
estimator ``Ae`` (ne x ne), ``Be``, ``Ce``, ``Me`` (ne), its innovation ``gate``, the
steady-state map ``Nxi`` (nt, eq. 4), ``Phi`` (N x nt, eq. 6) and ``M = I - H/L`` (N x N,
Algorithm 1); the FGM constants ``inv_L``, ``beta`` are shared by the axes (those of the
block-diagonal MIMO Hessian), so running the axes one after the other is exactly
Algorithm 1 on the paper's single QP.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .._shared.errors import InputError
from .. import __version__

__all__ = ["AxisTables", "ControllerTables", "controller_tables", "tables_document", "FORMAT"]

FORMAT = "afmscan-controller-tables"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class AxisTables:
    """One axis of the exported controller (see module docstring for the shapes)."""

    name: str
    n: int
    nd: int
    Ae: np.ndarray
    Be: np.ndarray
    Ce: np.ndarray
    Me: np.ndarray
    gate: float
    Nxi: np.ndarray
    Phi: np.ndarray
    M: np.ndarray
    xi_index: np.ndarray

    @property
    def nt(self):
        return self.n + self.nd + 1

    @property
    def ne(self):
        return self.n + 1


@dataclass(frozen=True)
class ControllerTables:
    """Everything the generated code is built from.

    Attributes
    ----------
    axes : tuple of AxisTables
    N, J_max : int
        Horizon and FGM iterations per sample.
    inv_L, beta, L, mu : float
        Algorithm 1's constants (shared by the axes).
    du_max_V : float
        Box bound of every move, control V per sample.
    tol_V : float
        FGM early exit (0: exactly ``J_max`` iterations).
    warm_start : bool
    Ts_s : float
    H, Phi : ndarray
        The paper's MIMO QP (:meth:`StageController.mimo_qp`), for the JSON only.
    config : dict
        The tuning (``MPCConfig`` as a dict) and the model's facts, for provenance.
    fixed : FixedTables or None
        The integer FGM (:mod:`afmscan.export.fixed`), when exporting fixed point.
    """

    axes: tuple
    N: int
    J_max: int
    inv_L: float
    beta: float
    L: float
    mu: float
    du_max_V: float
    tol_V: float
    warm_start: bool
    Ts_s: float
    H: np.ndarray
    Phi: np.ndarray
    config: dict
    fixed: object = None

    @property
    def m(self):
        return len(self.axes)

    @property
    def nx(self):
        return self.Phi.shape[1]

    @property
    def nu(self):
        return self.N * self.m

    @property
    def axis_names(self):
        return tuple(a.name for a in self.axes)


def _finite(name, x):
    x = np.asarray(x, float)
    if not np.all(np.isfinite(x)):
        raise InputError(f"the controller's {name} has non-finite entries; it cannot be exported")
    return x


def _json_safe(d):
    """Non-finite numbers (an innovation gate of ``inf``: the gate off) as text, for JSON."""
    if isinstance(d, dict):
        return {k: _json_safe(v) for k, v in d.items()}
    if isinstance(d, float) and not math.isfinite(d):
        return repr(d)
    return d


def controller_tables(controller, fixed=None) -> ControllerTables:
    """Gather the tables of ``controller`` (a ``StageController``) for export.

    Parameters
    ----------
    controller : StageController
    fixed : FixedTables, optional
        The fixed-point FGM (from :func:`afmscan.export.fixed.fixed_tables`).

    Raises
    ------
    InputError
        For a design the generated step cannot run: an axis without input delay (the
        closed loop's delay register needs at least one sample), or non-finite tables.
    """
    H, Phi, index = controller.mimo_qp()
    cfg = controller.config
    gate = float(cfg.estimator.innovation_gate_V)
    axes = []
    for k, a in enumerate(controller.axes):
        if a.delay_samples < 1:
            raise InputError(f"axis {a.name!r} has no input delay; the exported step (like afmscan's "
                             f"closed loop) needs a delay register of at least one sample")
        e = a.estimator
        axes.append(AxisTables(
            a.name, int(a.order), int(a.delay_samples),
            _finite("estimator A_o", e.Ao), _finite("estimator B_o", e.Bo[:, 0]),
            _finite("estimator C_o", e.Co[0]), _finite("estimator gain", e.M), gate,
            _finite("N_xi", a.N_xi), _finite("Phi", a.Phi), _finite("I - H/L", a.fgm.M),
            np.asarray(index[k], np.int64)))
    f = controller.axes[0].fgm
    model = controller.model
    info = {"mpc_config": _json_safe(asdict(cfg)), "model": {
        "axis_names": list(model.axis_names), "orders": list(model.orders), "Ts_s": model.Ts_s,
        "du_max_V": model.du_max_V, "u_max_V": model.u_max_V, "sensor_m_per_V": model.sensor_m_per_V}}
    du = {float(a.du_max_V) for a in controller.axes}
    if len(du) != 1:
        raise InputError("the axes have different slew bounds; the export assumes one du_max")
    return ControllerTables(tuple(axes), int(cfg.horizon), int(cfg.J_max), float(f.inv_L), float(f.beta),
                            float(f.L), float(f.mu), du.pop(), float(cfg.fgm_tol_V), bool(cfg.warm_start),
                            float(model.Ts_s), np.asarray(H, float), np.asarray(Phi, float), info, fixed)


def _mat(x):
    return np.asarray(x).tolist()


def tables_document(t: ControllerTables, version=None):
    """``tables.json``: the exported numbers and their meaning, JSON-ready.

    Floats are written by ``json`` as ``repr`` does, so they read back to the same doubles.
    """
    if version is None:
        version = __version__
    doc = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "afmscan_version": version,
        "orderings": {
            "xi": "eq. (3c): per axis its own states then its delay register (oldest first); then "
                  "u(k-1) of each axis. Axis a's incremental state is xi[xi_index[a]].",
            "U": "by time: [du_axis0(0), du_axis1(0), du_axis0(1), ...]; axis a's move i is U[i*NY + a]",
            "matrices": "row-major nested lists (rows first)",
        },
        "sizes": {"NY": t.m, "N": t.N, "NX": t.nx, "NU": t.nu, "J_max": t.J_max},
        "constants": {"inv_L": t.inv_L, "beta": t.beta, "one_plus_beta": 1.0 + t.beta, "L": t.L, "mu": t.mu,
                      "kappa": t.L / t.mu, "du_max_V": t.du_max_V, "fgm_tol_V": t.tol_V,
                      "warm_start": t.warm_start, "Ts_s": t.Ts_s, "sample_rate_Hz": 1.0 / t.Ts_s},
        "axes": [{
            "name": a.name, "order": a.n, "delay_samples": a.nd, "n_states": a.nt,
            "xi_index": a.xi_index.tolist(),
            "estimator": {"Ao": _mat(a.Ae), "Bo": _mat(a.Be), "Co": _mat(a.Ce), "M": _mat(a.Me),
                          "innovation_gate_V": a.gate if math.isfinite(a.gate) else None},
            "N_xi": _mat(a.Nxi), "Phi": _mat(a.Phi), "I_minus_H_over_L": _mat(a.M),
        } for a in t.axes],
        "mimo_qp": {"H": _mat(t.H), "Phi": _mat(t.Phi),
                    "note": "the paper's single QP of eq. (6); block diagonal over the axes in the U ordering"},
        "tuning": t.config,
        "units": {"y, r": "sensor V", "u, du, U": "control V", "position": "m = sensor V * sensor_m_per_V"},
    }
    if t.fixed is not None:
        doc["fixed_point"] = t.fixed.document()
    return doc
