"""Controller export for embedded targets: afmscan's MPC as C99, in float or fixed point.

:func:`export_controller` writes a folder (``afmscan export --target c``): ``afmscan_mpc.h``
and ``afmscan_mpc.c`` (one call of ``afmscan_step`` per sample is the whole controller;
``afmscan_fgm`` is the QP step alone, on the data ``afmscan step --save-qp`` logs),
``replay.c`` (a main that replays logged QPs and samples from stdin), ``tables.json`` and a
``README.md`` with the operation count, memory and the FPGA budget of the paper's Fig. 3.
:mod:`afmscan.export.verify` compiles an export and checks it against afmscan.
"""

from .job import TARGETS, ExportResult, export_controller

__all__ = ["export_controller", "ExportResult", "TARGETS"]
