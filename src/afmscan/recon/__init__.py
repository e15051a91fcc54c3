"""Compressed-sensing reconstruction of sub-sampled AFM images, baselines and metrics.

Every reconstructor takes ``(values, rows, cols, shape)``: measured heights in metres,
where they were measured in pixel units (fractional allowed: a bilinear forward operator
by default, see :mod:`.offgrid`; duplicates averaged) and the output shape; it returns the
image in metres. ``reconstruct(..., method="auto")`` (the default) chooses the method per
image from held-out samples (:mod:`.auto`).
"""

from .api import BASELINES, DEFAULT_METHOD, METHODS, describe_methods, reconstruct
from .auto import ReconResult, auto_reconstruct
from .baselines import biharmonic, linear
from .dct_bp import bp_dct
from .gmrf import gmrf
from .metrics import coverage, image_metrics
from .noise import estimate_noise
from .offgrid import SampleOperator, sample_operator
from .thin_plate import thin_plate
from .operators import Samples, sample_set
from .tv import bp_tv, tv_reconstruct

__all__ = ["reconstruct", "METHODS", "DEFAULT_METHOD", "BASELINES", "describe_methods",
           "bp_dct", "gmrf", "coverage", "tv_reconstruct", "bp_tv", "biharmonic", "linear", "image_metrics",
           "estimate_noise", "Samples", "sample_set", "ReconResult",
           "auto_reconstruct", "thin_plate", "SampleOperator", "sample_operator"]
