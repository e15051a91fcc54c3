"""An imaging run scored as the instrument would score it: against a simulated reference raster.

The seed authors judge a sub-sampled image by comparing it with a 1 Hz raster of the same area
taken on the same instrument, through their protocol (the calibration data's ``scoring``
block): the reference raster's lines detrended and pinned on flat columns, the μ-path samples
detrended for creep and each path referenced to its own maximum before the reconstruction, the
reconstruction TV (ROF) filtered, 30 px cropped, integer-pixel alignment by normalised
cross-correlation, PSNR and SSIM with the peak taken over both mean-removed images. The raster
of the same time is scored the same way (its lines levelled like the reference's).

:func:`score_as_instrument_run` does that for one run; the reference raster is simulated on the
run's own instrument (:func:`afmscan.sim.reference_raster.simulate_reference_raster`) with a seed
of its own, taken before the run (its z drift is its own).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..recon.instrument_score import score_as_instrument
from ..recon.reference_level import level_reference_raster, reference_mupaths
from ..sim.reference_raster import REFERENCE_LINE_RATE_HZ, simulate_reference_raster

__all__ = ["InstrumentScoring", "PATH_PATTERNS", "path_referencing_on", "reference_samples", "reference_raster",
           "score_as_instrument_run"]

#: Patterns whose targets are paths the tip scans engaged (per-path referencing applies).
PATH_PATTERNS = ("mupath", "lines", "adaptive")


@dataclass(frozen=True)
class InstrumentScoring:
    """The protocol's options (defaults: the seed authors').

    Attributes
    ----------
    rof_weight_m : float or None
        TV weight of the ROF filter on the reconstruction (metres of height; None: no filter).
        The authors do not publish theirs: 5 nm is fitted, jointly with the per-path tilt of
        ``npxy100a-2019``, on the CS rows of the 2019-04-26 calibration runs (the mean over rows
        of (ΔPSNR / 1.5 dB)² + (ΔSSIM / 0.05)², seeds 0 and 1: 1.15 at 5 nm, 1.19 at 4 nm, 1.44
        at 3 nm, 3.97 at 1 nm; `research/instrument26/rof_weight.py`; docs/instrument.md).
    crop_px : int
        Pixels cropped on each side before the comparison, on a 512 px image (the authors');
        on another grid in proportion (:meth:`for_shape`).
    align : bool
        Integer-pixel alignment by normalised cross-correlation.
    max_shift_px : int
        The largest shift the alignment tries, on a 512 px image; in proportion elsewhere.
    reference_line_rate_Hz : float
        The reference raster's line rate.
    """

    rof_weight_m: float | None = 5e-9
    crop_px: int = 30
    align: bool = True
    max_shift_px: int = 20
    reference_line_rate_Hz: float = REFERENCE_LINE_RATE_HZ

    def summary(self):
        return asdict(self)

    def for_shape(self, shape):
        """``(crop_px, max_shift_px)`` on a grid of ``shape``: the 512 px figures in proportion."""
        k = min(shape) / 512.0
        return int(round(self.crop_px * k)), max(1, int(round(self.max_shift_px * k)))


def path_referencing_on(instrument, pattern):
    """Whether the run's samples are referenced per path before reconstruction (``path_reference="auto"``).

    On for a path pattern (:data:`PATH_PATTERNS`) on an instrument with z drift or per-path
    height errors: what the seed authors do with their μ-path data. Off otherwise (the ideal
    instrument keeps its earlier numbers bit for bit).
    """
    z = instrument.z
    return pattern in PATH_PATTERNS and bool(z.per_path or z.z_drift_m_per_s or z.z_drift_random_walk_m_per_sqrt_s)


def reference_samples(samples):
    """The heights of a scan's samples after the protocol's creep detrend and per-path referencing."""
    return reference_mupaths(samples["height_m"], samples["t_s"], np.asarray(samples["target"], np.int64))


def reference_raster(z_m, size_m, Ts_s, instrument, seed, scoring=None, sensor_noise_m_rms=1e-9, cancel=None):
    """The simulated reference raster of a run (see the module docstring; None if ``cancel`` was set)."""
    sc = scoring or InstrumentScoring()
    rate = sc.reference_line_rate_Hz
    rows = np.asarray(z_m).shape[0]
    return simulate_reference_raster(z_m, size_m, Ts_s, rate, timing=instrument.timing, z_errors=instrument.z,
                                     sensor_noise_m_rms=sensor_noise_m_rms, seed=seed,
                                     start_s=-rows / rate, cancel=cancel)


def score_as_instrument_run(reference_m, reconstruction_m=None, raster_m=None, scoring=None):
    """Scores of a run's reconstruction and raster against its reference raster.

    Parameters
    ----------
    reference_m : ndarray
        The run's reference raster (:func:`reference_raster`).
    reconstruction_m : ndarray, optional
        A reconstruction from sub-sampled data (ROF filtered by the protocol before scoring).
    raster_m : ndarray, optional
        A raster image (the equal-time raster, or the run itself for a raster pattern): its lines
        levelled as the reference's.
    scoring : InstrumentScoring, optional

    Returns
    -------
    dict
        ``reconstruction`` and ``equal_time_raster`` (each None when not given): each
        :func:`score_as_instrument`'s ``psnr_db``, ``ssim``, ``shift_px``, ``compared_shape``,
        ``data_range_m``; ``gain_db`` and ``gain_ssim`` (reconstruction minus raster) when both
        are given; ``protocol`` (the options); ``reference_raster`` (its line rate, time, kind).
    """
    sc = scoring or InstrumentScoring()
    crop, shift = sc.for_shape(np.shape(reference_m))
    kw = dict(crop_px=crop, align=sc.align, max_shift_px=shift)

    def pick(r):
        return {k: r[k] for k in ("psnr_db", "ssim", "shift_px", "compared_shape", "data_range_m")}

    cs = ras = None
    if reconstruction_m is not None:
        cs = pick(score_as_instrument(reference_m, reconstruction_m, rof_weight_m=sc.rof_weight_m, **kw))
    if raster_m is not None:
        ras = pick(score_as_instrument(reference_m, level_reference_raster(raster_m)[0], **kw))
    both = cs is not None and ras is not None
    return {"reconstruction": cs, "equal_time_raster": ras,
            "gain_db": cs["psnr_db"] - ras["psnr_db"] if both else None,
            "gain_ssim": cs["ssim"] - ras["ssim"] if both else None,
            "protocol": {**sc.summary(), "crop_px_here": crop, "max_shift_px_here": shift},
            "reference_raster": {"line_rate_Hz": sc.reference_line_rate_Hz,
                                 "time_s": np.shape(reference_m)[0] / sc.reference_line_rate_Hz,
                                 "kind": "kinematic (afmscan.sim.reference_raster)"}}
