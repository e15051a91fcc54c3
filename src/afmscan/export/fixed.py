"""``--fixed Qm.n``: afmscan's fixed-point FGM (:mod:`afmscan.control.fixed_point`) for export.

How ``Qm.n`` maps to afmscan's design
-------------------------------------
The user names the format of the *iterates* (``f``, ``t``, ``U``, ``v`` of Algorithm 1, in
units of ``du_max``, so the box is ``[-1, 1]``): ``m`` integer bits, ``n`` fraction bits and
a sign bit, a data word of ``W = m + n + 1`` bits. Every other quantity gets the format of
:func:`~afmscan.control.fixed_point.design_fixed_point` for the same ``W`` (``I - H/L`` and
``beta`` in ``Q1.(W-2)``, ``Phi T^-1 / (L du_max)`` and the scaled state ``z = T xi`` with
as many fraction bits as their ranges allow), and the MAC accumulator keeps 4 guard bits.
``Q3.28`` is afmscan's own 32-bit design (the paper's word size).

A request is refused, in one line naming the limit, when

* ``W > 32`` (the exported tables are ``int32_t``, products ``int64_t``);
* ``m`` is too small for ``v = (1 + beta) U_{j+1} - beta U_j``, which reaches ``1 + 2 beta``;
* the word is too small for the tables: ``Phi_s`` or ``z`` need more integer bits than the
  word has, or ``I - H/L`` rounded to ``Q1.(W-2)`` is no longer a contraction (the rounded
  Hessian is not positive definite, so the FGM would not converge), or an ``int64``
  accumulator could overflow. The message gives the smallest word that works.

The state range ``z_max`` (what ``z`` must represent) is measured by default on afmscan's
closed loop for the largest setpoint change the stage can make (one-sided travel to the
other side), with 25 % headroom: :func:`default_z_max`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from ..control.fixed_point import design_fixed_point, state_scaling
from ..sim.closed_loop import simulate
from ..sim.qp_log import qp_log_arrays
from ..stage.truth import truth_plant

__all__ = ["parse_qformat", "FixedTables", "fixed_tables", "default_z_max", "MAX_WORD", "GUARD_BITS"]

MAX_WORD = 32
GUARD_BITS = 4
Z_HEADROOM = 1.25
_QRE = re.compile(r"^[Qq](\d{1,2})\.(\d{1,2})$")


def parse_qformat(text, name="--fixed"):
    """``"Q3.28"`` -> ``(3, 28)``: integer and fraction bits of the iterates (sign bit apart)."""
    m_ = _QRE.match(str(text).strip())
    if not m_:
        raise InputError(f"{name} must be a Q-format Qm.n (m integer bits, n fraction bits, a sign bit; "
                         f"e.g. Q3.28 for 32-bit words), got {text!r}")
    return int(m_.group(1)), int(m_.group(2))


@dataclass(frozen=True)
class FixedTables:
    """The integer FGM of an export.

    Attributes
    ----------
    qformat : str
        The user's ``Qm.n`` (the iterates' format).
    fp : FixedPointFGM
        afmscan's design on the MIMO QP (what :func:`afmscan.control.fixed_point.fgm_fixed`
        runs); the per-axis integer blocks below are cut from it.
    z_max : float
    M_int, Phi_int : tuple of ndarray
        Per axis, ``fp.M_int`` (N x N) and ``fp.Phi_int`` (N x nt) restricted to the axis.
    T : tuple of ndarray
        Per axis, the state scaling of its incremental state.
    ub_int : tuple of ndarray
        Per axis, the box in iterate units.
    """

    qformat: str
    fp: object
    z_max: float
    M_int: tuple
    Phi_int: tuple
    T: tuple
    ub_int: tuple

    @property
    def word(self):
        return self.fp.word

    def document(self):
        fp = self.fp
        return {
            "qformat": self.qformat, "word_bits": fp.word, "formats": fp.formats(),
            "fraction_bits": {"M": fp.fmt_M.frac, "Phi": fp.fmt_Phi.frac, "z": fp.fmt_z.frac,
                              "iterates": fp.fmt_v.frac, "beta": fp.fmt_beta.frac},
            "shifts": {"M": fp.sh_M, "Phi": fp.sh_Phi, "beta": fp.sh_b, "guard": fp.guard},
            "word_limits": [fp.fmt_v.min_int, fp.fmt_v.max_int],
            "one_plus_beta_int": fp.b1_int, "beta_int": fp.b2_int,
            "iterate_unit_V": fp.du_scale, "z_max": self.z_max,
            "T_mimo": fp.T.tolist(), "M_int_mimo": fp.M_int.tolist(), "Phi_int_mimo": fp.Phi_int.tolist(),
            "ub_int_mimo": fp.ub_int.tolist(),
            "axes": [{"M_int": M.tolist(), "Phi_int": P.tolist(), "T": T.tolist(), "ub_int": u.tolist()}
                     for M, P, T, u in zip(self.M_int, self.Phi_int, self.T, self.ub_int)],
            "arithmetic": "products exact in int64; each product rounded half up (add 2^(s-1), arithmetic "
                          "shift right by s) to the accumulator (iterate format + guard bits); sums rounded "
                          "the same way to the iterate format and saturated to the word; line 4 an integer "
                          "clip to +-ub_int; inputs quantised by round-half-even and saturation",
        }


def default_z_max(controller, truth=None, seed=0, headroom=Z_HEADROOM):
    """Largest ``|T xi_e|`` on afmscan's closed loop (float FGM) over the largest setpoint
    change the stage can make, times ``headroom``.

    Both axes go from rest to minus the one-sided travel (20 ms), then to plus the travel
    (20 ms): a step of twice the travel, the largest change a centred scan field needs.
    """
    model = controller.model
    truth = truth or truth_plant(model)
    travel = model.u_max_V * min(model.dc_gains().values()) * model.sensor_m_per_V
    n = int(round(0.02 / model.Ts_s))
    r = np.concatenate([np.full((n, model.n_inputs), -0.999 * travel), np.full((n, model.n_inputs), 0.999 * travel)])
    res = simulate(controller, truth, r, seed=seed, log_qp=True)
    xi = qp_log_arrays(controller, res)["xi_e"]
    return float(headroom * np.max(np.abs(xi * state_scaling(controller))))


def _design(H, Phi, du, W, T, z_max, L, mu, m):
    return design_fixed_point(H, Phi, du, W, T, z_max, L, mu, iterate_int_bits=m, guard_bits=GUARD_BITS)


def _problem(fp, gap):
    """Why the word of ``fp`` is too small for the tables (None if it is not); ``gap`` is
    ``mu / L``, the distance of ``I - H/L``'s largest eigenvalue from 1."""
    W = fp.word
    rho = float(np.max(np.abs(np.linalg.eigvals(fp.fmt_M.to_float(fp.M_int)))))
    if not rho < 1.0:
        return (f"I - H/L rounded to {fp.fmt_M.describe()} has spectral radius {rho:.6f}: mu/L = {gap:.2g} "
                f"is below its rounding error, so the rounded Hessian is not positive definite and the FGM "
                f"would not converge")
    # int64 accumulators, worst case over W-bit inputs (each product rounded by its shift)
    top = 2.0 ** (W - 1)
    acc_f = float(np.abs(fp.Phi_int).sum(axis=1).max()) * top * 2.0 ** -fp.sh_Phi
    acc_t = float(np.abs(fp.M_int).sum(axis=1).max()) * top * 2.0 ** -fp.sh_M + top * 2.0 ** fp.guard
    if max(acc_f, acc_t) >= 2.0 ** 62:
        return "an int64 accumulator could overflow"
    return None


def fixed_tables(controller, qformat, z_max=None, name="--fixed"):
    """Design the fixed-point FGM of ``controller`` for ``Qm.n`` (see module docstring).

    Parameters
    ----------
    controller : StageController
    qformat : str
        ``"Qm.n"``.
    z_max : float, optional
        Largest scaled state to represent (default :func:`default_z_max`).
    name : str
        The option, for messages.

    Returns
    -------
    FixedTables

    Raises
    ------
    InputError
        For a malformed or unusable format (one line naming the limit).
    """
    m_bits, n_bits = parse_qformat(qformat, name)
    W = m_bits + n_bits + 1
    text = f"Q{m_bits}.{n_bits}"
    if W > MAX_WORD:
        raise InputError(f"{name} {text} is a {W}-bit word (m + n + 1); the exported tables are int32, "
                         f"so m + n + 1 must be at most {MAX_WORD}")
    if controller.config.fgm_tol_V > 0:
        raise InputError(f"{name}: afmscan's fixed-point FGM runs exactly J_max iterations; export a "
                         f"design with fgm_tol_V = 0")
    f = controller.axes[0].fgm
    v_max = 1.0 + 2.0 * f.beta
    m_min = max(0, math.floor(math.log2(v_max)) + 1)
    if m_bits < m_min:
        raise InputError(f"{name} {text}: the iterates need at least {m_min} integer bits (v = (1+beta) U - "
                         f"beta U_prev reaches {v_max:.3f} du_max); use Q{m_min}.{max(1, W - 1 - m_min)}")
    if n_bits < 1:
        raise InputError(f"{name} {text}: the iterates need at least 1 fraction bit")
    H, Phi, index = controller.mimo_qp()
    T = state_scaling(controller)
    if z_max is None:
        z_max = default_z_max(controller)
    if not (np.isfinite(z_max) and z_max > 0):
        raise InputError("z_max must be a positive number")
    du = float(controller.model.du_max_V)

    Phi_s_max = float(np.max(np.abs(Phi / (f.L * du) / T[None, :])))
    ranges = (("Phi T^-1 / (L du_max)", Phi_s_max), ("z = T xi", float(z_max)))

    def attempt(word):
        for what, top in ranges:
            ib = 0 if top == 0 else max(0, math.floor(math.log2(top)) + 1)
            if ib > word - 1:
                return None, f"{what} reaches {top:.4g} and needs {ib} integer bits besides the sign"
        fp = _design(H, Phi, du, word, T, z_max, f.L, f.mu, m_bits)
        why = _problem(fp, f.mu / f.L)
        return (None, why) if why else (fp, None)

    fp, why = attempt(W)
    if fp is None:
        smallest = next((w for w in range(W + 1, MAX_WORD + 1) if attempt(w)[0] is not None), None)
        hint = (f"the smallest word for these tables is {smallest} bits, e.g. Q{m_bits}.{smallest - 1 - m_bits}"
                if smallest else f"no word of up to {MAX_WORD} bits holds them")
        raise InputError(f"{name} {text}: a {W}-bit word is too small for the tables ({why}); {hint}")
    m = len(controller.axes)
    N = controller.config.horizon
    M_int, Phi_int, Ts, ub = [], [], [], []
    for k in range(m):
        rows = np.arange(N) * m + k
        idx = np.asarray(index[k])
        M_int.append(fp.M_int[np.ix_(rows, rows)].copy())
        Phi_int.append(fp.Phi_int[np.ix_(rows, idx)].copy())
        Ts.append(fp.T[idx].copy())
        ub.append(fp.ub_int[rows].copy())
        others = np.setdiff1d(np.arange(N * m), rows)
        if np.any(fp.M_int[np.ix_(rows, others)]) or np.any(np.delete(fp.Phi_int[rows], idx, axis=1)):
            raise InputError("the fixed-point tables are not block diagonal over the axes; cannot split them")
    return FixedTables(text, fp, float(z_max), tuple(M_int), tuple(Phi_int), tuple(Ts), tuple(ub))
