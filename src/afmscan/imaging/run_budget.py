"""What one imaging run costs, estimated before anything is planned or simulated.

Each stage of :func:`afmscan.imaging.image_specimen` checks its own need against the budget
when it starts (the scan's simulated samples: :mod:`afmscan.sim.sim_budget`; the
reconstruction: :mod:`afmscan.recon.budget`). A batch of files runs one after another, so
its time is the sum of its runs': :func:`run_seconds` adds up the same estimates for one run
before it runs, and :func:`afmscan.imaging.batch.plan_batch` checks the batch's total before
the first run.

The estimate is the stages' own bounds, summed: the scan (every target's move counted at its
timeout, as the scan's check does; a continuous path's samples from its plan), the
equal-time raster (as long as the scan, on the same closed loop), the instrument's
reference raster (kinematic, :mod:`afmscan.sim.reference_raster`: 1.0 s per 12.8 million
samples measured there, counted at :data:`REFERENCE_SECONDS_PER_SAMPLE`) and the
reconstruction (:func:`afmscan.recon.budget.recon_seconds`; three of them with ``uncertainty``,
the borrowed σ's GMRF fit and second run). Like every budget estimate it errs on the large side.
"""

from __future__ import annotations

from dataclasses import replace

from ..control import MPCConfig
from ..plan.planner import is_continuous, plan_pattern, target_lengths_px
from ..recon.budget import recon_seconds
from ..sim.instrument import load_instrument
from ..sim.sim_budget import seconds_per_sample, target_sample_counts
from ..stage.npxy100a import npxy100a
from .as_instrument import InstrumentScoring
from .config import ImageConfig

__all__ = ["run_seconds", "REFERENCE_SECONDS_PER_SAMPLE"]

#: Seconds per sample of the kinematic reference raster (measured 8e-8, rounded up).
REFERENCE_SECONDS_PER_SAMPLE = 2e-7
#: Reconstructions a run with ``uncertainty`` costs (the method, the GMRF fit, the second run).
_UNCERTAINTY_REPEATS = 3


def _scan_samples(shape, size_m, cfg, timing, Ts_s):
    """Simulated samples of the sub-sampled scan (or of the raster, for ``pattern="raster"``)."""
    rows, cols = shape
    if cfg.pattern == "raster":
        rate = rows / float(cfg.frame_time_s) if cfg.frame_time_s is not None else float(cfg.line_rate_Hz)
        return rows / rate / Ts_s
    if is_continuous(cfg.pattern):
        plan = plan_pattern(shape, size_m, cfg.pattern, cfg.fraction, cfg.seed, Ts_s=Ts_s,
                            speed_m_per_s=None if cfg.frame_time_s is not None else timing.scan_speed_m_per_s(size_m[0]),
                            frame_time_s=cfg.frame_time_s, **(cfg.path_params or {}))
        return plan.n_samples + timing.move_timeout_s / Ts_s
    lengths = target_lengths_px(shape, size_m, cfg.pattern, cfg.fraction, cfg.seed)
    total, _ = target_sample_counts(lengths, size_m[0] / cols, size_m[0], timing, Ts_s)
    return total


def run_seconds(specimen, config=None, model=None):
    """Budgeted CPU seconds of ``image_specimen(specimen, config)``, before it runs.

    Parameters
    ----------
    specimen : Specimen
    config : ImageConfig, optional
    model : StageModel, optional
        Default: the built-in NPXY100A.

    Returns
    -------
    float
        Seconds: the scan, the equal-time raster, the reference raster and the reconstruction,
        each as its stage's own budget check counts it (see the module docstring).

    Examples
    --------
    >>> from afmscan.sim.specimens import cs20ng_grating
    >>> s = run_seconds(cs20ng_grating((64, 64)), ImageConfig(fraction=0.2))
    >>> 0 < s < 60
    True
    """
    cfg = (config or ImageConfig()).check()
    model = model or npxy100a()
    shape = tuple(cfg.shape) if cfg.shape is not None else tuple(specimen.z_m.shape)
    size_m = (float(specimen.x_size_m), float(specimen.y_size_m))
    Ts_s = float(model.Ts_s)
    inst = load_instrument(cfg.instrument)
    timing = replace(cfg.timing or inst.timing, line_rate_Hz=float(cfg.line_rate_Hz))
    per_sample = seconds_per_sample(cfg.mpc or MPCConfig())
    n_scan = _scan_samples(shape, size_m, cfg, timing, Ts_s)
    seconds = n_scan * per_sample
    if cfg.pattern == "raster":
        return seconds
    if cfg.equal_time_raster:
        seconds += n_scan * per_sample
    if cfg.as_instrument:
        rate = (cfg.scoring or InstrumentScoring()).reference_line_rate_Hz
        seconds += shape[0] / rate / Ts_s * REFERENCE_SECONDS_PER_SAMPLE
    return seconds + recon_seconds(shape, cfg.method, _UNCERTAINTY_REPEATS if cfg.uncertainty else 1)
