"""The reconstruction benchmark: quality and wall time per image x pattern x fraction x method.

Each real height map is levelled (plane, median of rows), sub-sampled with a seeded
pattern (random pixels or μ-paths), reconstructed by every method, and compared with the
full map (:func:`afmscan.recon.image_metrics`). Cases run in parallel on a
dask.distributed cluster (a local one by default: processes, one thread each, so every
timing is single-core) or synchronously in-process. The summary checks the issue's
targets and reports each as PASS or MISS with the measured figure.

Sizes: an image is used at its native size N, and at 2N by bicubic upsampling (marked
``upsampled``; for size scaling of the timings, its quality figures flatter the methods).
Other sizes are skipped and reported. μ-path length: ``mupath_px`` pixels, by default
``round(51 N / 512)`` (500 nm on a 5 µm, 512 px scan = 51 px, scaled with the pixel
count: 26 px at 256).

The benchmark is split by job: :mod:`.recon_images` (discovery, sets, loading and sizing),
:mod:`.recon_cases` (cases, their seeded samples, one case run), :mod:`.recon_runner`
(:func:`run_recon_bench`: dask or in-process), :mod:`.recon_targets` (the evaluators and the
summary), :mod:`.recon_outputs` (CSV, JSON, Markdown) and :mod:`.recon_figures`. This module is
their face: the public names of all of them.
"""

from __future__ import annotations

from .recon_cases import PATTERNS, case_mask, case_seed, make_cases, mupath_length_px, run_case, sampled_cases
from .recon_figures import examples_figure, quality_figure
from .recon_images import (CALIBRATION, IMAGE_EXTENSIONS, default_image_paths, discover_images, image_set,
                           prepare_images)
from .recon_outputs import result_to_json, write_outputs
from .recon_runner import run_recon_bench, warm_up
from .recon_targets import (REFERENCE, TARGETS, TARGETS_14, evaluate_issue14, evaluate_targets, format_summary,
                            paired_cases)

__all__ = ["discover_images", "prepare_images", "make_cases", "sampled_cases", "run_case", "run_recon_bench",
           "paired_cases", "evaluate_issue14", "image_set", "CALIBRATION", "TARGETS_14",
           "evaluate_targets", "format_summary", "write_outputs", "default_image_paths", "result_to_json",
           "PATTERNS", "TARGETS", "IMAGE_EXTENSIONS", "REFERENCE", "case_seed", "case_mask", "mupath_length_px",
           "warm_up", "quality_figure", "examples_figure"]
