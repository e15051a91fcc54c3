"""The ``afmscan`` command line: a package of thin commands over the library.

Each command parses its options, makes one library call and formats the result; the
library owns every default and every check. Errors: see :mod:`afmscan.cli._app`.

Modules: ``stage_cmds`` (model, identify), ``control_cmds`` (step), ``study_cmds`` (tune,
fgm-study), ``plan_cmds`` (plan, scan), ``image_cmd`` (image), ``recon_cmds``
(reconstruct), ``compare_cmd`` (compare), ``calibrate_cmd`` (calibrate), ``sample_cmd`` (sample),
``file_cmds`` (info, convert), ``export_cmd`` (export), ``view_cmd`` (view), ``bench_cmds``
(bench ...); shared option types in ``options``. A command's module is imported when the command
runs (:data:`afmscan.cli._app.COMMAND_MODULES`), so each imports the library at its top.
"""

from ._app import main

__all__ = ["main"]
