"""Design of the input-constrained MPC of the paper's Section III for a stage model.

The axes of the stage are decoupled, so with the decision vector ordered by axis the
condensed Hessian ``H`` and ``Phi`` of eq. (6) are block diagonal: afmscan designs one
``N``-variable QP per axis (two N-variable FGMs cost half of one 2N-variable FGM) and
exports the paper's single MIMO QP (decision vector ordered by time, state ordered as in
eq. 3c) for outside checks with :meth:`StageController.mimo_qp`.

Per-axis state of the incremental form (eq. 3), in this order: the axis' own states
``x_i``, its delay register (``reg[j] = u(k - n_d + j)``), and ``xi_u = u(k-1)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .._shared.errors import InputError
from ..stage.axis import delay_block
from .controller_budget import check_controller_budget
from .condensed import condense, linear_gain, terminal_cost
from .estimator import AxisEstimator, EstimatorConfig, design_estimator
from .fgm import FGMData, fgm_data
from .incremental import incremental_form, steady_state_map
from .preview import preview_gain, preview_matrix
from .._shared.cache import cache_key, load_arrays, store_arrays
# the seed and the SDP design by module: a test that replaces them (no solving) is seen here
from . import _inverse_optimal_seed, inverse_optimal
from importlib.metadata import version
from .._shared.validate import check_choice

__all__ = ["MPCConfig", "AxisController", "StageController", "design_controller", "axis_weights",
           "design_axis_controller", "design_controller_with_weights", "WEIGHTINGS", "DEFAULT_GAMMA"]

WEIGHTINGS = ("inverse-optimal", "output")
#: ``R = gamma I`` of each weighting's default tuning (:meth:`MPCConfig.for_weighting`).
DEFAULT_GAMMA = {"inverse-optimal": 1500.0, "output": 0.06}


@dataclass(frozen=True)
class MPCConfig:
    """Tuning of the MPC (eq. 5) and of its FGM solver (Algorithm 1).

    Attributes
    ----------
    horizon : int
        ``N``, the number of future moves (default 4). The terminal cost is the Riccati
        solution, so the unconstrained MPC is the LQR law for every ``N``; ``N`` changes the
        loop only while a slew bound is active, which at the default gamma happens in at
        most 2 % of the samples of any step the stage can make (docs/control.md), while
        kappa(H) grows with ``N`` (16.6 at N = 4, 79 at 8, 165 at 12) and with it the FGM
        iterations a converged QP needs (20 at N = 4, 30 at 8, 40 at 12).
    weighting : {"inverse-optimal", "output"}
        How the state weight is chosen (see :func:`axis_weights`). The default is the
        paper's: damp the resonances rather than cancel them, which keeps the loop stable
        when the real resonances differ from the model's (``output`` settles faster on
        the exact model but tolerates no resonance shift; ``afmscan bench faults``).
    gamma : float
        ``R = gamma I``. Default 1500 with the inverse-optimal weighting (the fastest row of
        Table I: an 8 um step settles within 1 % in 3.64 / 4.56 ms, x / y; kappa(H) = 16.6 at
        N = 4). With ``weighting="output"``, 0.06 is the comparable choice
        (:data:`DEFAULT_GAMMA`).
    q_output : float
        ``weighting="output"`` only: weight of the output error, ``q_output C_i' C_i``.
    q_state : float
        ``weighting="output"`` only: weight ``q_state I`` on the axis' balanced states.
    J_max : int
        FGM iterations per sample (default 20, the paper's). At the default tuning 20
        iterations solve the QPs of an 8 um step to a p99 relative error of 1.2e-3 (max
        4.3e-3) against the exact solution, and certify a contraction of 0.27 of the initial
        error from any start (``afmscan bench control``, docs/control.md).
    fgm_tol_V : float
        Early exit of the FGM when no move changes by more than this between iterations.
        0 (the default) runs exactly ``J_max`` iterations as Algorithm 1 does.
    warm_start : bool
        Start each solve from the previous solution shifted by one step (default) or cold
        from zero.
    estimator : EstimatorConfig
        Noise intensities of the disturbance estimator.
    """

    horizon: int = 4
    weighting: str = "inverse-optimal"
    gamma: float = 1500.0
    q_output: float = 1.0
    q_state: float = 0.0
    J_max: int = 20
    fgm_tol_V: float = 0.0
    warm_start: bool = True
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)

    def __post_init__(self):
        if int(self.horizon) < 1:
            raise InputError("horizon must be at least 1")
        check_choice("weighting", self.weighting, WEIGHTINGS)
        if not self.gamma > 0:
            raise InputError("gamma (R = gamma I) must be positive")
        if self.q_output < 0 or self.q_state < 0 or (self.q_output == 0 and self.q_state == 0):
            raise InputError("q_output and q_state must be non-negative and not both zero")
        if int(self.J_max) < 1:
            raise InputError("J_max must be at least 1")
        if self.fgm_tol_V < 0:
            raise InputError("fgm_tol_V must not be negative")

    @classmethod
    def for_weighting(cls, weighting="inverse-optimal", gamma=None, **fields):
        """The default tuning of a weighting; ``gamma=None`` takes that weighting's
        :data:`DEFAULT_GAMMA`. Other fields (``horizon``, ``J_max``, ...) pass through."""
        check_choice("weighting", weighting, WEIGHTINGS)
        return cls(weighting=weighting, gamma=DEFAULT_GAMMA[weighting] if gamma is None else gamma, **fields)

    @classmethod
    def named(cls, name="default", weighting=None, gamma=None, **fields):
        """A named tuning of :data:`TUNINGS`, with optional changes.

        Parameters
        ----------
        name : str
            One of :data:`TUNINGS` (``None``: ``"default"``).
        weighting : str, optional
            Another weighting than the tuning's; ``gamma`` then defaults to that weighting's
            :data:`DEFAULT_GAMMA`.
        gamma : float, optional
        **fields
            Other fields to change (``horizon``, ``J_max``, ...); ``None`` values are ignored.

        Raises
        ------
        InputError
            For an unknown name.
        """
        name = "default" if name is None else name
        check_choice("tuning", name, TUNINGS)
        base = TUNINGS[name]
        changes = {k: v for k, v in fields.items() if v is not None}
        if weighting is not None and weighting != base.weighting:
            check_choice("weighting", weighting, WEIGHTINGS)
            changes.update(weighting=weighting, gamma=DEFAULT_GAMMA[weighting])
        if gamma is not None:
            changes["gamma"] = gamma
        return replace(base, **changes)


#: Named tunings (``MPCConfig.named(name)``, ``--tuning NAME``). See :data:`TUNING_NOTES` for
#: where each one's numbers come from; docs/control.md has the measurements.
TUNINGS = {
    "default": MPCConfig(),
    "paper-table1": MPCConfig(horizon=12, gamma=5000.0, J_max=20),
    "paper-contrast": MPCConfig(horizon=12, gamma=30.0, J_max=1715),
}

#: Why each named tuning has its numbers.
TUNING_NOTES = {
    "default": "Section V's rule applied: the fastest gamma of Table I (1500; 8 um settles in 3.64 / 4.56 ms) at "
               "the shortest horizon whose kappa(H) (16.6) lets J = 20 iterations solve the closed loop's QPs "
               "(p99 relative error 1.2e-3 on an 8 um step, certified contraction 0.27). N does not change the "
               "unconstrained law (the terminal cost is the Riccati solution).",
    "paper-table1": "The paper's own choice of Table I, N = 12 and R = 5000 I with J = 20 (kappa 56 with this "
                    "stage's inverse-optimal Q, against the paper's 381): converged too (p99 error 4.0e-3), "
                    "settles in 5.72 / 6.96 ms.",
    "paper-contrast": "The tuning of the paper's Figs. 5-7 contrast: N = 12, R = 30 I (kappa 5 900), where the "
                      "saturated linear law fails from 7.2 um while the MPC settles every step to 30 um. J = 1715 is "
                      "the certificate's (studies.fgm_bounds.certified_iterations_for_error: relative error "
                      "<= 1e-2 from any start in the box); J = 20 would leave the QPs unsolved (p99 error 0.51). "
                      "Not real time: the FPGA of the paper fits J <= 37 in the 40 us sample.",
}


@dataclass(frozen=True)
class AxisController:
    """Everything the controller of one axis precomputes offline.

    Attributes
    ----------
    name : str
    At, Bt, Ct : ndarray
        Incremental model of the axis (eq. 3), ``n_i + n_d + 1`` states.
    N_xi : ndarray
        Steady-state map of eq. (4) (column for this axis' reference).
    Q, R, Qp : ndarray
        Weights of eq. (5); ``Qp`` from the Riccati equation.
    H, Phi : ndarray
        Condensed QP of eq. (6).
    K : ndarray
        Unconstrained gain of eq. (7).
    fgm : FGMData
        Algorithm 1's constants. ``L`` and ``mu`` are those of the whole (block-diagonal)
        MIMO Hessian, so running the per-axis blocks is exactly Algorithm 1 on the paper's
        single 2N-variable QP.
    estimator : AxisEstimator
    du_max_V : float
    Psi : ndarray, shape (N, N)
        Preview matrix (:mod:`afmscan.control.preview`): with the future reference increments
        ``delta(j) = r(k+j+1) - r(k+j)`` the QP's linear term is ``Phi xi_e - Psi delta``.
    K_preview : ndarray, shape (N,)
        The linear law's gain on them, ``Delta u = -K xi_e + K_preview delta``.
    """

    name: str
    order: int
    delay_samples: int
    At: np.ndarray
    Bt: np.ndarray
    Ct: np.ndarray
    N_xi: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    Qp: np.ndarray
    H: np.ndarray
    Phi: np.ndarray
    K: np.ndarray
    fgm: FGMData
    estimator: AxisEstimator
    du_max_V: float
    Psi: np.ndarray
    K_preview: np.ndarray

    @property
    def n_states(self):
        return self.At.shape[0]

    @property
    def kappa(self):
        """Condition number of this axis' own Hessian block."""
        w = np.linalg.eigvalsh(self.H)
        return float(w[-1] / w[0])


@dataclass(frozen=True)
class StageController:
    """An MPC design for every axis of a stage model."""

    model: object
    config: MPCConfig
    axes: tuple

    @property
    def kappa(self):
        """Condition number of the MIMO Hessian (block diagonal over the axes)."""
        return self.axes[0].fgm.kappa

    def axis(self, name):
        for a in self.axes:
            if a.name == name:
                return a
        raise InputError(f"unknown axis {name!r}")

    def mimo_qp(self):
        """The paper's single QP: ``H`` (N m x N m) and ``Phi`` (N m x n_s~) of eq. (6).

        Decision vector ordered by time (``mu(0) = [du_x, du_y]``, ...); state ordered as
        eq. (3c): the 48 plant states of eq. (1), then ``xi_u = [u_x(k-1), u_y(k-1)]``.

        Returns
        -------
        H, Phi : ndarray
        state_index : list of ndarray
            For each axis, the positions in the MIMO state of its per-axis state vector.
        """
        m = len(self.axes)
        N = self.config.horizon
        n_plant = sum(a.order + a.delay_samples for a in self.axes)
        H = np.zeros((N * m, N * m))
        Phi = np.zeros((N * m, n_plant + m))
        index = []
        start = 0
        for k, a in enumerate(self.axes):
            nk = a.order + a.delay_samples
            idx = np.concatenate([np.arange(start, start + nk), [n_plant + k]])
            index.append(idx)
            rows = np.arange(N) * m + k
            H[np.ix_(rows, rows)] = a.H
            Phi[np.ix_(rows, idx)] = a.Phi
            start += nk
        return H, Phi, index


_INVERSE_Q_CACHE = {}


def _inverse_optimal_Q(axis):
    """Inverse-optimal ``Q_i`` of one axis: two SDPs of ~0.5 s each, so kept in memory and on
    disk (:mod:`afmscan._shared.cache`); the built-in stage's come solved with the package
    (:mod:`afmscan.control._inverse_optimal_seed`).

    A stored weight is found by a portable key (the axis' fingerprint, the SDP code's digest and
    the solvers' versions) and used only if it passes
    :func:`afmscan.control.inverse_optimal.check_weights` for this model; otherwise the SDPs
    are solved.
    """
    key = cache_key("inverse-optimal-Q", axis.fingerprint(), _inverse_optimal_seed.sdp_source_digest(), version("cvxpy"),
                    version("scs"), version("clarabel"))
    found = None
    for hit in (_INVERSE_Q_CACHE.get(key), load_arrays("inverse-optimal", key)):
        if hit is not None and "Q" in hit and "K" in hit and inverse_optimal.check_weights(axis, hit["Q"], hit["K"])[0]:
            found = hit
            break
    if found is None:
        seeded = _inverse_optimal_seed.seeded_weights(axis)     # the built-in stage's, solved ahead of time and checked
        if seeded is not None:
            found = {"Q": seeded[0], "K": seeded[1]}
    if found is None:
        res = inverse_optimal.design_axis(axis)
        inverse_optimal.require_feasible({axis.name: res})
        found = {"Q": np.array(res.Q), "K": np.array(res.K)}
        store_arrays("inverse-optimal", key, found)
    if len(_INVERSE_Q_CACHE) > 32:
        _INVERSE_Q_CACHE.clear()
    _INVERSE_Q_CACHE[key] = found
    return np.array(found["Q"])


def axis_weights(axis, config: MPCConfig):
    """Stage weights ``Q`` (incremental state) and ``R`` of one axis.

    ``weighting="inverse-optimal"`` (default): eq. (8), ``Q = diag(Q_i, 0_{n_d}, 0)`` with
    ``Q_i`` the weight that makes a resonance-damping pole placement LQR-optimal
    (:mod:`afmscan.control.inverse_optimal`, the paper's Section V-1).
    ``weighting="output"``: ``Q = diag(q_output C_i'C_i + q_state I, 0_{n_d}, 0)``.
    Both have ``R = gamma``.
    """
    n = axis.order
    nt = n + axis.delay_samples + 1
    Q = np.zeros((nt, nt))
    if config.weighting == "inverse-optimal":
        Q[:n, :n] = _inverse_optimal_Q(axis)
    else:
        Q[:n, :n] = config.q_output * (axis.C.T @ axis.C) + config.q_state * np.eye(n)
    R = np.array([[config.gamma]])
    return Q, R


def design_axis_controller(axis, Q, R, config, du_max_V):
    """Design one axis' MPC from explicit weights ``Q`` (incremental state) and ``R`` (1 x 1).

    Raises
    ------
    ValueError
        For weights of the wrong shape, an indefinite ``Q``, a non-positive ``R``, a tuning
        without a stabilising Riccati solution, or an unconstrained law that is not stabilising.
    """
    A, B = delay_block(axis.A, axis.B, axis.delay_samples)
    C = np.hstack([axis.C, np.zeros((1, axis.delay_samples))])
    At, Bt, Ct = incremental_form(A, B, C)
    N_xi, N_u = steady_state_map(At, Bt, Ct)
    if np.max(np.abs(N_u)) > 1e-9:
        raise InputError(f"axis {axis.name!r}: eq. (4) gives a non-zero N_u")
    Q = np.array(Q, float)
    R = np.atleast_2d(np.array(R, float))
    nt = At.shape[0]
    if Q.shape != (nt, nt):
        raise InputError(f"axis {axis.name!r}: the state weight must be {nt} x {nt} (axis states, "
                         f"delay register, input state), got {Q.shape}")
    if R.shape != (1, 1) or not R[0, 0] > 0:
        raise InputError(f"axis {axis.name!r}: R must be a positive scalar")
    Q = 0.5 * (Q + Q.T)
    if np.linalg.eigvalsh(Q)[0] < -1e-9 * max(1.0, np.abs(Q).max()):
        raise InputError(f"axis {axis.name!r}: the state weight Q is not positive semidefinite")
    Qp = terminal_cost(At, Bt, Q, R)
    H, Phi = condense(At, Bt, Q, R, Qp, int(config.horizon))
    K = linear_gain(H, Phi, 1)
    rho = np.max(np.abs(np.linalg.eigvals(At - Bt @ K)))
    if not rho < 1:
        raise InputError(f"axis {axis.name!r}: the unconstrained law (7) is not stabilising "
                         f"(spectral radius {rho:.4f}); change the tuning")
    est = design_estimator(axis, config.estimator)
    Psi = preview_matrix(At, Bt, Q, Qp, N_xi[:, 0], int(config.horizon))
    K_preview = preview_gain(H, Psi)
    for M_ in (At, Bt, Ct, N_xi, Q, R, Qp, H, Phi, K, Psi, K_preview):
        M_.setflags(write=False)
    return AxisController(axis.name, axis.order, axis.delay_samples, At, Bt, Ct, N_xi[:, 0],
                          Q, R, Qp, H, Phi, K[0], fgm_data(H), est, float(du_max_V), Psi, K_preview)


def _shared_fgm_constants(axes):
    """Give every axis the L, mu and beta of the block-diagonal MIMO Hessian (Algorithm 1)."""
    L = max(a.fgm.L for a in axes)
    mu = min(a.fgm.mu for a in axes)
    return tuple(replace(a, fgm=fgm_data(a.H, L, mu)) for a in axes)


def design_controller(model, config: MPCConfig | None = None) -> StageController:
    """Design the MPC (and its linear law, estimator and FGM data) for every axis.

    Parameters
    ----------
    model : StageModel
        The control model (eq. 1).
    config : MPCConfig, optional

    Returns
    -------
    StageController

    Raises
    ------
    ValueError
        When the tuning has no stabilising Riccati solution or the law is not stabilising.

    References
    ----------
    Braker & Pao, Sections III and IV.
    """
    cfg = config or MPCConfig()
    weights = [axis_weights(a, cfg) for a in model.axes]
    return design_controller_with_weights(model, [Q for Q, _ in weights], [R for _, R in weights], cfg)


def design_controller_with_weights(model, Q_axes, R_axes, config: MPCConfig | None = None):
    """The MPC of :func:`design_controller` with explicit per-axis weights.

    Parameters
    ----------
    model : StageModel
    Q_axes : sequence or dict of ndarray
        Per axis (in model order, or by axis name) the stage weight of its incremental
        state (``n_i + n_d + 1`` square: own states, delay register, input state).
    R_axes : sequence or dict of float
        Per axis the weight of ``Delta u``.
    config : MPCConfig, optional
        Horizon, J_max, warm start and estimator. Its ``weighting``, ``gamma``,
        ``q_output`` and ``q_state`` are ignored (the explicit weights replace them;
        ``AxisController.Q`` and ``.R`` hold the weights used).

    Returns
    -------
    StageController
    """
    cfg = config or MPCConfig()
    check_controller_budget(model, cfg.horizon)

    def pick(x, k, a):
        return x[a.name] if isinstance(x, dict) else x[k]

    axes = [design_axis_controller(a, pick(Q_axes, k, a), pick(R_axes, k, a), cfg, model.du_max_V)
            for k, a in enumerate(model.axes)]
    return StageController(model, cfg, _shared_fgm_constants(axes))
