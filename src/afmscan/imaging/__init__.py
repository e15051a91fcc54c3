"""The main job, ``afmscan image``: plan, scan on the stage, reconstruct, compare, write.

:func:`image_specimen` runs the pipeline on a specimen and returns an :class:`ImagingRun`;
:func:`write_outputs` writes its folder, whole or not at all.

The names are imported on first use (PEP 562), so that ``afmscan.imaging.warmup`` can start a
first run's compiling child before the job's own imports (~1.5 s) are paid.
"""

import importlib

_WHERE = {"image_file": "job", "default_out_dir": "job", "image_specimen": "run", "ImagingRun": "run",
          "write_outputs": "outputs", "check_outputs": "outputs", "OUTPUT_FILES": "outputs",
          "report_markdown": "report", "ImageConfig": "config", "check_run": "run", "plan_batch": "batch",
          "run_batch": "batch"}

__all__ = ["image_file", "default_out_dir", "image_specimen", "ImagingRun", "write_outputs", "check_outputs",
           "report_markdown", "OUTPUT_FILES", "ImageConfig", "check_run", "plan_batch", "run_batch"]


def __getattr__(name):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
