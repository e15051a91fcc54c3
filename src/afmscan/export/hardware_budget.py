"""FPGA budget of the FGM in the paper's Fig. 3 architecture (one sequential MAC per row).

The matrix-vector products of Algorithm 1 run on ``m = N n_u`` multiply-accumulate units,
one per row of the result: each MAC computes one dot product sequentially, one product per
clock cycle, and the same MACs serve line 1 (``f = Phi xi_e / L``, ``n_s`` columns), line 3
(``[I - H/L  f] [v; -1]``, ``N n_u + 1`` columns) and line 5 (``[U_{j+1} U_j] [1+beta; -beta]``,
2 columns). A pass over ``c`` columns costs ``c + pass_overhead`` cycles (pipeline fill and
write-back).

DSP slices: a Spartan-6 DSP48A1 multiplies 18 x 18 bits, so a ``W``-bit multiplier takes
``ceil((W - 1) / 17)^2`` slices: 1 up to 18 bits, 4 from 19 to 35 bits (the paper: "no
difference in implementing operations between 19 and 32 bits"). The cRIO-9082's LX150 has
180. For N = 12, two axes and 32 bits: 24 MACs x 4 = 96 slices, the paper's figure.

The state estimate (the paper's ``G_o``: ``n_s + n_o`` states, driven by ``u`` and ``nu``)
and the error state ``xi_e = [xi; xi_u] - N_xi nu_e`` are computed on the same MAC array
before the solve (rows beyond ``m`` take more passes). Everything must fit in the sample
period (40 us at 25 kHz) at the FPGA clock (default 40 MHz, the cRIO FPGA's base clock).
Converter and I/O time is a parameter (default 0: not modelled).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .._shared.errors import InputError

__all__ = ["HardwareConfig", "dsp_per_multiplier", "fgm_budget", "budget_for_controller"]


@dataclass(frozen=True)
class HardwareConfig:
    """FPGA facts (defaults: NI cRIO-9082, Xilinx Spartan-6 LX150, 40 MHz, 25 kHz loop).

    Attributes
    ----------
    clock_Hz : float
    dsp_slices : int
        DSP slices available (LX150: 180).
    dsp_input_bits : int
        Signed operand width of one DSP multiplier (DSP48A1: 18).
    pass_overhead_cycles : int
        Cycles added to each sequential MAC pass (pipeline latency, write-back).
    projection_cycles : int
        Cycles of line 4 (a clip, in parallel over rows).
    io_time_s : float
        ADC/DAC and other time outside the MAC array that the sample must also hold.
    sample_period_s : float
    """

    clock_Hz: float = 40e6
    dsp_slices: int = 180
    dsp_input_bits: int = 18
    pass_overhead_cycles: int = 4
    projection_cycles: int = 1
    io_time_s: float = 0.0
    sample_period_s: float = 40e-6

    def __post_init__(self):
        if not self.clock_Hz > 0 or not self.sample_period_s > 0:
            raise InputError("clock and sample period must be positive")
        if self.dsp_slices < 1 or self.dsp_input_bits < 2:
            raise InputError("need at least one DSP slice of at least 2 bits")
        if self.pass_overhead_cycles < 0 or self.projection_cycles < 0 or self.io_time_s < 0:
            raise InputError("overheads must not be negative")


def dsp_per_multiplier(word_bits, dsp_input_bits=18):
    """DSP slices of one signed ``word_bits`` x ``word_bits`` multiplier."""
    word_bits = int(word_bits)
    if word_bits < 2:
        raise InputError("word size must be at least 2 bits")
    per = dsp_input_bits - 1                 # unsigned bits per partial product
    return math.ceil((word_bits - 1) / per) ** 2


def fgm_budget(n_vars, n_states, J_max, word_bits, estimator_states, estimator_columns,
               n_outputs=2, hw: HardwareConfig | None = None):
    """Cycles, time and DSP slices of one sample (estimator, error state, FGM solve).

    Parameters
    ----------
    n_vars : int
        QP variables ``N n_u`` = number of MACs (rows of Fig. 3).
    n_states : int
        Columns of ``Phi`` (the incremental state, 50 in the paper).
    J_max : int
        FGM iterations.
    word_bits : int
    estimator_states, estimator_columns : int
        Rows and columns of the estimator update.
    n_outputs : int
        Reference inputs of the error-state computation.
    hw : HardwareConfig

    Returns
    -------
    dict
    """
    hw = hw or HardwareConfig()
    m, ns, J = int(n_vars), int(n_states), int(J_max)
    if m < 1 or ns < 1 or J < 0:
        raise InputError("n_vars and n_states must be positive, J_max non-negative")
    ov = hw.pass_overhead_cycles

    def passes(rows):
        return math.ceil(rows / m)

    c_f = ns + ov
    c_iter = (m + 1 + ov) + hw.projection_cycles + (2 + ov)
    c_solve = c_f + J * c_iter
    c_est = passes(estimator_states) * (estimator_columns + ov)
    c_err = passes(ns) * (1 + n_outputs + ov)
    c_sample = c_est + c_err + c_solve
    t = c_sample / hw.clock_Hz
    budget_cycles = (hw.sample_period_s - hw.io_time_s) * hw.clock_Hz
    J_fit = math.floor((budget_cycles - c_est - c_err - c_f) / c_iter) if budget_cycles > c_est + c_err + c_f else 0
    dsp_each = dsp_per_multiplier(word_bits, hw.dsp_input_bits)
    dsp = m * dsp_each
    return {
        "word_bits": int(word_bits), "macs": m, "dsp_per_multiplier": dsp_each, "dsp_slices": dsp,
        "dsp_available": hw.dsp_slices, "dsp_fit": dsp <= hw.dsp_slices,
        "max_macs_at_word": hw.dsp_slices // dsp_each,
        "cycles_f": c_f, "cycles_per_iteration": c_iter, "cycles_solve": c_solve,
        "cycles_estimator": c_est, "cycles_error_state": c_err, "cycles_sample": c_sample,
        "J_max": J, "clock_Hz": hw.clock_Hz, "time_solve_s": c_solve / hw.clock_Hz,
        "time_sample_s": t + hw.io_time_s, "sample_period_s": hw.sample_period_s,
        "fits_period": bool(t + hw.io_time_s <= hw.sample_period_s),
        "max_J_in_period": int(max(0, J_fit)), "hardware": asdict(hw),
    }


def budget_for_controller(controller, word_bits=32, J_max=None, hw: HardwareConfig | None = None):
    """:func:`fgm_budget` for a :class:`~afmscan.control.mpc.StageController`, with the
    paper's estimator ``G_o`` (``n_s + n_o`` states driven by ``u`` and ``nu``)."""
    H, Phi, _ = controller.mimo_qp()
    m = len(controller.axes)
    n_plant = Phi.shape[1] - m
    est_states = n_plant + m
    return fgm_budget(H.shape[0], Phi.shape[1], controller.config.J_max if J_max is None else J_max,
                      word_bits, est_states, est_states + 2 * m, m, hw)
