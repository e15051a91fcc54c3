"""Fixed-point Algorithm 1 as an FPGA computes it: integers, rounding shifts, saturation.

Every quantity is a signed two's-complement word of ``W`` bits with its own binary point
(a Q-format ``Q(I, F)``, ``I + F + 1 = W``), chosen offline from its range
(:func:`qformat_for`):

=================  =====================================================================
quantity           format
=================  =====================================================================
``I - H/L``        ``M``: entries in (-2, 2) (eigenvalues in [0, 1)), so ``F = W - 2``
``Phi_s``          ``Phi T^-1 / (L du_max)``: the linear term from the *scaled* state
``z = T xi_e``     state scaled by the paper's ``T_jj = 1 / |xi_ss,j|`` (Section V-A)
iterates           ``t, U, v, f`` in units of ``du_max`` (the box is ``[-1, 1]``); a few
                   integer bits of headroom (``t`` and ``f`` saturate, which the
                   projection onto ``[-1, 1]`` makes harmless while ``|f| > |Mv| + 1``)
``beta, 1+beta``   ``F = W - 2``
=================  =====================================================================

Arithmetic (:func:`fgm_fixed`: the numba kernel :mod:`afmscan.control._fixed_point_kernel` and
its numpy twin :mod:`afmscan.control._fixed_point_numpy`, bit for bit equal):

* a product of two ``W``-bit words is exact in int64 (``W <= 32``); it is rounded (round
  half up: add ``2^(s-1)``, arithmetic shift right by ``s``) to the accumulator format,
  which keeps ``guard_bits`` more fraction bits than the output (a MAC accumulator is
  wider than the data words: a DSP48's is 48 bits); the accumulator itself never
  overflows in int64 for these sizes;
* the accumulated dot product is rounded to the output format and saturated to ``W``
  bits;
* the projection is an integer clip to ``+-ub`` (1 in iterate units, exactly
  representable); the momentum line is a two-term dot product ``[U_new U] [1+beta; -beta]``
  like the paper's Fig. 3 architecture.

The float reference is :func:`afmscan.control.fgm.fgm_solve` on the same QP; the study of
error against word size and iterations (the paper's Fig. 4) is
:mod:`afmscan.studies.fgm_accuracy`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from .._shared.kernels import kernel_module
from .fgm import fgm_constants
from ._fixed_point_numpy import round_shift
from .._shared.validate import check_choice

__all__ = ["QFormat", "qformat_for", "FixedPointFGM", "design_fixed_point", "state_scaling",
           "round_shift", "saturate", "fgm_fixed", "SCALINGS"]

SCALINGS = ("steady-state", "none")


@dataclass(frozen=True)
class QFormat:
    """Signed fixed-point format: ``word`` bits of which ``frac`` are fraction bits."""

    word: int
    frac: int

    def __post_init__(self):
        if not 2 <= int(self.word) <= 32:
            raise InputError(f"word size must be 2..32 bits, got {self.word}")
        if not 0 <= int(self.frac) <= 62:
            raise InputError(f"fraction bits out of range: {self.frac}")

    @property
    def int_bits(self):
        return self.word - 1 - self.frac

    @property
    def min_int(self):
        return -(1 << (self.word - 1))

    @property
    def max_int(self):
        return (1 << (self.word - 1)) - 1

    @property
    def lsb(self):
        return 2.0 ** -self.frac

    def to_int(self, x):
        """Round to nearest (half away from zero) and saturate, as an offline quantiser does."""
        q = np.round(np.asarray(x, float) * 2.0 ** self.frac)
        return np.clip(q, self.min_int, self.max_int).astype(np.int64)

    def to_float(self, i):
        return np.asarray(i, np.int64).astype(float) * 2.0 ** -self.frac

    def describe(self):
        return f"Q{self.int_bits}.{self.frac}"


def qformat_for(max_abs, word, extra_int_bits=0):
    """The format of ``word`` bits with the most fraction bits that holds ``+-max_abs``.

    ``extra_int_bits`` adds headroom. Raises ``ValueError`` if ``max_abs`` needs more integer
    bits than the word has.
    """
    max_abs = float(max_abs)
    if not np.isfinite(max_abs) or max_abs < 0:
        raise InputError("max_abs must be a finite non-negative number")
    ib = 0 if max_abs == 0 else max(0, math.floor(math.log2(max_abs)) + 1)
    ib += int(extra_int_bits)
    frac = int(word) - 1 - ib
    if frac < 0:
        raise InputError(f"a range of +-{max_abs:g} needs {ib} integer bits: more than a "
                         f"{word}-bit word holds")
    return QFormat(int(word), frac)


def saturate(x, fmt: QFormat):
    return np.clip(np.asarray(x, np.int64), fmt.min_int, fmt.max_int)


def state_scaling(controller, floor=0.05, method="steady-state"):
    """Diagonal state scaling ``T`` of the paper's Section V-A for the MIMO error state.

    ``T_jj = 1 / |xi_ss,j|`` with ``xi_ss = N_xi`` for a unit reference on each axis (eq. 4),
    in the ordering of :meth:`StageController.mimo_qp`. States whose steady state is (near)
    zero would get an unbounded scale, so ``|xi_ss,j|`` is floored at ``floor`` times the
    largest ``|xi_ss|`` of the same axis. ``method="none"`` gives ``T = I``.
    """
    check_choice("state scaling", method, SCALINGS)
    _, Phi, index = controller.mimo_qp()
    T = np.ones(Phi.shape[1])
    if method == "none":
        return T
    for k, a in enumerate(controller.axes):
        ss = np.abs(np.asarray(a.N_xi, float))
        T[index[k]] = 1.0 / np.maximum(ss, floor * ss.max())
    return T


@dataclass(frozen=True)
class FixedPointFGM:
    """Integer data of Algorithm 1 for one word size (see module docstring).

    All ``*_int`` arrays are int64 holding ``W``-bit values; ``sh_*`` are the rounding
    shifts from a product to the accumulator format; ``guard`` the accumulator's extra
    fraction bits.
    """

    word: int
    fmt_M: QFormat
    fmt_Phi: QFormat
    fmt_z: QFormat
    fmt_v: QFormat
    fmt_beta: QFormat
    M_int: np.ndarray
    Phi_int: np.ndarray
    ub_int: np.ndarray
    b1_int: int
    b2_int: int
    guard: int
    T: np.ndarray
    du_max: float
    du_scale: float        # iterate unit: U = du_scale * u

    @property
    def sh_M(self):
        return self.fmt_M.frac + self.fmt_v.frac - (self.fmt_v.frac + self.guard)

    @property
    def sh_Phi(self):
        return self.fmt_Phi.frac + self.fmt_z.frac - (self.fmt_v.frac + self.guard)

    @property
    def sh_b(self):
        return self.fmt_beta.frac + self.fmt_v.frac - (self.fmt_v.frac + self.guard)

    def formats(self):
        return {"M": self.fmt_M.describe(), "Phi": self.fmt_Phi.describe(), "z": self.fmt_z.describe(),
                "iterates": self.fmt_v.describe(), "beta": self.fmt_beta.describe(),
                "accumulator_guard_bits": self.guard}

    def quantize_state(self, xi_e):
        """``z = T xi_e`` in the state format (the ADC/estimator side delivers it so)."""
        return self.fmt_z.to_int(np.asarray(xi_e, float) * self.T)

    def quantize_iterate(self, U_V):
        """Volts to iterate units (an initial iterate), projected onto the box."""
        u = self.fmt_v.to_int(np.asarray(U_V, float) / self.du_scale)
        return np.clip(u, -self.ub_int, self.ub_int)

    def to_volts(self, U_int):
        return self.fmt_v.to_float(U_int) * self.du_scale


def design_fixed_point(H, Phi, du_max, word, T, z_max, L=None, mu=None, ub=None,
                       iterate_int_bits=3, guard_bits=4):
    """Quantise Algorithm 1's data for a ``word``-bit datapath.

    Parameters
    ----------
    H, Phi : ndarray
        The QP of eq. (6) (or its preconditioned form ``DHD``, ``D Phi``).
    du_max : float
        Box bound (volts); the iterate unit is ``max(ub)`` (``du_max`` without ``ub``).
    ub : ndarray, optional
        Per-variable bounds (a diagonally preconditioned QP, ``du_max / D_i``).
    word : int
        Word size ``W`` (2..32).
    T : ndarray
        Diagonal state scaling (:func:`state_scaling`).
    z_max : float
        Largest ``|z|`` to represent (sets the state format).
    L, mu : float, optional
        Algorithm 1's constants (default: the extreme eigenvalues of ``H``).
    iterate_int_bits : int
        Integer bits of the iterates (range ``+-2^I`` in units of the bound).
    guard_bits : int
        Extra fraction bits of the MAC accumulator.

    Returns
    -------
    FixedPointFGM
    """
    H = np.asarray(H, float)
    Phi = np.asarray(Phi, float)
    n = H.shape[0]
    if L is None or mu is None:
        w = np.linalg.eigvalsh(H)
        L = float(w[-1]) if L is None else float(L)
        mu = float(w[0]) if mu is None else float(mu)
    _, beta = fgm_constants(L, mu)
    ubv = np.full(n, float(du_max)) if ub is None else np.broadcast_to(np.asarray(ub, float), (n,)).copy()
    if np.any(ubv <= 0):
        raise InputError("box bounds must be positive")
    # Iterate unit c = max bound: U = c u. Algorithm 1 is invariant to a scalar change of
    # unit (M = I - H/L unchanged, f = q / (L c)); the box is |u_i| <= ub_i / c <= 1.
    c = float(ubv.max())
    M = np.eye(n) - H / L
    Phi_s = Phi / (L * c) / np.asarray(T, float)[None, :]
    fmt_M = QFormat(int(word), int(word) - 2)
    fmt_beta = QFormat(int(word), int(word) - 2)
    if int(word) - 1 - int(iterate_int_bits) < 1:
        raise InputError(f"a {word}-bit word is too short for {iterate_int_bits} integer bits of iterate")
    fmt_v = QFormat(int(word), int(word) - 1 - int(iterate_int_bits))
    fmt_Phi = qformat_for(np.abs(Phi_s).max(), word)
    fmt_z = qformat_for(z_max, word)
    return FixedPointFGM(
        int(word), fmt_M, fmt_Phi, fmt_z, fmt_v, fmt_beta,
        fmt_M.to_int(M), fmt_Phi.to_int(Phi_s), fmt_v.to_int(ubv / c),
        int(fmt_beta.to_int(1.0 + beta)), int(fmt_beta.to_int(beta)), int(guard_bits),
        np.asarray(T, float).copy(), float(du_max), c)


def fgm_fixed(fp: FixedPointFGM, Z, U0, J, backend="numba"):
    """Integer Algorithm 1 for a batch of QPs by the numba kernel
    (:mod:`afmscan.control._fixed_point_kernel`) or its numpy twin
    (:mod:`afmscan.control._fixed_point_numpy`): same arguments, identical integers.

    Returns
    -------
    int64 ndarray (K, J + 1, n)
        ``U_j`` for ``j = 0..J`` in iterate units.
    """
    fgm_fixed_batch = kernel_module(__package__, "fixed_point", backend).fgm_fixed_batch
    return fgm_fixed_batch(fp.M_int, fp.Phi_int, np.ascontiguousarray(Z, np.int64),
                           np.ascontiguousarray(U0, np.int64), fp.ub_int, fp.b1_int, fp.b2_int,
                           fp.sh_M, fp.sh_Phi, fp.sh_b, fp.guard, fp.fmt_v.min_int, fp.fmt_v.max_int,
                           int(J))
