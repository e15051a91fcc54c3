"""What one sample of an exported controller costs: operations, memory, FPGA budget.

The counts are those of the generated code (``afmscan_mpc.c``), axis by axis, with ``ne = n+1``
estimator states, ``nt`` incremental states, ``N`` moves and ``J`` iterations:

===================  ==============================  ==========================================
part                 multiply-adds                   other operations
===================  ==============================  ==========================================
estimator            ``ne`` (innovation), ``ne``     1 compare (the gate)
                     (filter), ``ne^2`` (prediction)
                     + ``ne`` (input)
error state          ``nt``
warm start                                           ``N`` copies, ``2N`` compares (box)
FGM line 1           ``N nt`` + ``N`` (``1/L``)
FGM per iteration    ``N^2`` (line 3), ``2N`` (line  ``2N`` compares (line 4)
                     5)
===================  ==============================  ==========================================

In fixed point each FGM product is also rounded (an add and a shift) and each dot product
saturated (two compares). The FPGA budget is :func:`afmscan.export.hardware_budget.budget_for_controller`
(the paper's Fig. 3: one sequential MAC per row of the MIMO QP).
"""

from __future__ import annotations
from ..export.hardware_budget import budget_for_controller, HardwareConfig
from dataclasses import replace

__all__ = ["operation_count", "memory_bytes", "fpga_budget"]


def operation_count(t):
    """Multiply-adds per sample of the generated step, by part and in all (see module docstring).

    Returns
    -------
    dict
        ``estimator``, ``error_state``, ``fgm_f``, ``fgm_iterations``, ``fgm`` and ``total``
        multiply-adds; ``per_iteration``; ``compares``; ``flops`` (2 per multiply-add, float).
    """
    J, N = t.J_max, t.N
    est = sum(a.ne + a.ne + a.ne * a.ne + a.ne for a in t.axes)
    err = sum(a.nt for a in t.axes)
    f = sum(N * a.nt + N for a in t.axes)
    per_it = sum(N * N + 2 * N for _ in t.axes)
    fgm = f + J * per_it
    total = est + err + fgm
    compares = t.m + 2 * t.nu + J * 2 * t.nu
    mimo_dense = t.nu * t.nx + t.nu + J * (t.nu * t.nu + 2 * t.nu)
    return {"estimator": est, "error_state": err, "fgm_f": f, "per_iteration": per_it, "fgm_iterations": J * per_it,
            "fgm": fgm, "total": total, "flops": 2 * total, "compares": compares,
            "fgm_dense_mimo": mimo_dense, "J_max": J}


def memory_bytes(t):
    """Bytes of the static tables, of the state between samples and of the stack of one call.

    The table count is that of the C file (``afmscan_table_bytes``; tests check the two agree);
    the state size assumes 8-byte doubles and 4-byte ints without padding beyond alignment.
    """
    fx = t.fixed
    d, i32, i = 8, 4, 4
    tables = 0
    for k, a in enumerate(t.axes):
        tables += d * (a.ne * a.ne + 3 * a.ne + a.nt) + i * a.nt
        if fx is None:
            tables += d * (t.N * a.nt + t.N * t.N)
        else:
            tables += i32 * (t.N * a.nt + t.N * t.N + t.N) + d * a.nt
    ne = sum(a.ne for a in t.axes)
    nd = sum(a.nd for a in t.axes)
    doubles = 2 * ne + nd + 2 * t.m + t.nx + 2 * t.nu
    state = d * doubles + i * t.m
    state += (-state) % d                 # struct padding to the alignment of double
    stack = (4 * t.N * (d if fx is None else i32)) + (0 if fx is None else i32 * (t.nx + 2 * t.nu))
    return {"tables": tables, "state": state, "stack_fgm": stack}


def fpga_budget(controller, word_bits=32, hw=None):
    """The Fig. 3 budget of ``controller`` at ``word_bits`` (sample period: the model's)."""
    hw = replace(hw or HardwareConfig(), sample_period_s=controller.model.Ts_s)
    return budget_for_controller(controller, int(word_bits), None, hw)
