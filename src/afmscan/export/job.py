"""``afmscan export``: write an exported controller's folder, whole or not at all."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

from .._shared.fileio import atomic_dir, check_output
from .._shared.jsonutil import json_default
from .._shared.fileio import default_output_dir
from .c_source import render_c_sources
from .cost import fpga_budget, memory_bytes, operation_count
from .fixed import fixed_tables
from .readme import readme_text
from .tables import controller_tables, tables_document
from .verify import find_cc, verify_export
from .._shared.validate import check_choice

__all__ = ["TARGETS", "ExportResult", "export_controller", "render_export"]

#: What ``--target`` accepts.
TARGETS = ("c",)
TABLES, README = "tables.json", "README.md"


@dataclass(frozen=True)
class ExportResult:
    """What an export wrote and what it costs.

    Attributes
    ----------
    out : str
        The folder.
    files : tuple of str
    operations : dict
        :func:`afmscan.export.cost.operation_count`.
    memory : dict
        :func:`afmscan.export.cost.memory_bytes`.
    fpga : dict
        :func:`afmscan.export.cost.fpga_budget` at the export's word size (32 for float).
    arithmetic : str
    verification : dict or None
        :func:`afmscan.export.verify.verify_export`, with ``verify=True``.
    """

    out: str
    files: tuple
    operations: dict
    memory: dict
    fpga: dict
    arithmetic: str
    verification: dict | None = field(default=None)

    def summary(self):
        return {"out": self.out, "files": list(self.files), "arithmetic": self.arithmetic,
                "operations": self.operations, "memory_bytes": self.memory, "fpga": self.fpga,
                "verification": self.verification}


def check_target(target):
    return check_choice("--target", target, TARGETS)


def render_export(controller, fixed=None, z_max=None):
    """The texts of an export (file name -> text) and its tables, costs and FPGA budget.

    Returns
    -------
    files : dict
    tables : ControllerTables
    """
    fx = fixed_tables(controller, fixed, z_max) if fixed is not None else None
    t = controller_tables(controller, fx)
    files = render_c_sources(t)
    files[TABLES] = json.dumps(tables_document(t), indent=1, default=json_default, allow_nan=False) + "\n"
    return files, t


def export_controller(controller, out=None, target="c", fixed=None, z_max=None, overwrite=False, verify=False,
                      progress=None):
    """Export ``controller`` for an embedded target into the folder ``out``.

    Parameters
    ----------
    controller : StageController
        Any design (:func:`afmscan.control.mpc.design_controller` and friends).
    out : str or os.PathLike, optional
        The folder to create (refused if it exists, unless ``overwrite``); default
        ``afmscan-out/export-<target>`` (``-q<m>.<n>`` added for fixed point).
    target : {"c"}
    fixed : str, optional
        ``"Qm.n"``: the FGM in fixed point (:mod:`afmscan.export.fixed`); default float.
    z_max : float, optional
        Fixed point: the largest scaled state ``|T xi|`` to represent.
    overwrite : bool
        ``--force``.
    verify : bool
        Compile the export with ``cc`` and check it against afmscan (its figures go into
        the README): :func:`afmscan.export.verify.verify_export`.
    progress : callable(str), optional

    Returns
    -------
    ExportResult

    Raises
    ------
    InputError
        For an unknown target, an existing folder without ``overwrite``, a bad or too small
        Q-format, or ``verify`` without a C compiler.
    """
    say = progress or (lambda msg: None)
    check_target(target)
    if out is None:
        out = default_output_dir(f"export-{target}" + (f"-{str(fixed).lower()}" if fixed else ""))
    check_output(out, overwrite=overwrite, kind="folder", name="--out", parents=True)
    if verify:
        find_cc(required=True)
    files, t = render_export(controller, fixed, z_max)
    ops, mem = operation_count(t), memory_bytes(t)
    budget = fpga_budget(controller, t.fixed.word if t.fixed is not None else 32)
    checks = None
    if verify:
        checks = verify_export(controller, files, t, progress=say)
    files[README] = readme_text(t, ops, mem, budget, checks)
    with atomic_dir(out, overwrite=overwrite, parents=True) as tmp:
        for name, text in files.items():
            with open(os.path.join(tmp, name), "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)
    arith = f"fixed point {t.fixed.qformat}" if t.fixed is not None else "double"
    return ExportResult(os.fspath(out), tuple(sorted(files)), ops, mem, budget, arith, checks)
