"""The main job, ``afmscan image``: plan, scan on the stage, reconstruct, compare, write.

:func:`image_specimen` runs the pipeline on a specimen and returns an :class:`ImagingRun`;
:func:`write_outputs` writes its folder, whole or not at all.
"""

from .job import default_out_dir, image_file
from .outputs import OUTPUT_FILES, check_outputs, write_outputs
from .report import report_markdown
from .run import ImagingRun, image_specimen

__all__ = ["image_file", "default_out_dir", "image_specimen", "ImagingRun", "write_outputs", "check_outputs", "report_markdown", "OUTPUT_FILES"]
