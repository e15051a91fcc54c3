"""What a closed-loop simulation of n samples costs, checked against the budget before it runs.

Measured here (shared 2-core machine) with :func:`afmscan.sim.step.step_response`: about 430
bytes per simulated sample (1.1 kB with the QP log of ``step --save-qp``) and 5-7 us per sample;
the scan loop keeps its logs per move or μ-path and a decimated trajectory, so its peak memory is
set by its longest single segment. The constants round these up.
"""

from __future__ import annotations

import math

from .._shared.budget import check_budget
from .._shared.errors import InputError
import numpy as np

__all__ = ["check_samples", "check_scan_budget", "scan_sample_counts", "target_sample_counts", "check_line_rate",
           "max_line_rate_Hz", "BYTES_PER_SAMPLE", "BYTES_PER_SAMPLE_QP_LOG", "SECONDS_PER_SAMPLE", "FGM_SECONDS_PER_MAC", "seconds_per_sample"]

#: bytes of logs per simulated sample (measured 430)
BYTES_PER_SAMPLE = 600
#: bytes per sample when every QP is logged (measured 1130)
BYTES_PER_SAMPLE_QP_LOG = 1500
#: seconds per simulated sample (measured 5-7 us for steps, 2 us in the scan kernel)
SECONDS_PER_SAMPLE = 1e-5
#: seconds per FGM multiply-add and axis, ``J_max (N^2 + 8 N)`` of them per sample (measured with
#: step_response: 0.4 ns per J N^2 at N = 12-24, 1.3 ns at N = 4 with the per-iteration work;
#: J = 1715 at N = 12, the "paper-contrast" tuning, costs 200 us per sample)
FGM_SECONDS_PER_MAC = 5e-10


def seconds_per_sample(config=None, n_axes=2):
    """Budgeted seconds per simulated sample of a closed loop with this MPC tuning (an
    :class:`~afmscan.control.MPCConfig` or anything with ``horizon`` and ``J_max``):
    :data:`SECONDS_PER_SAMPLE` plus the FGM's iterations, which dominate at large ``J_max``."""
    if config is None:
        return SECONDS_PER_SAMPLE
    N, J = float(config.horizon), float(config.J_max)
    return SECONDS_PER_SAMPLE + n_axes * J * (N * N + 8.0 * N) * FGM_SECONDS_PER_MAC


def check_samples(duration_s, Ts_s, name="--duration", passes=1, bytes_per_sample=BYTES_PER_SAMPLE,
                  sample_seconds=SECONDS_PER_SAMPLE):
    """Refuse a simulation of ``duration_s`` at ``Ts_s`` (``passes`` times) over the budget.

    ``name`` is the option (or argument) that set the duration; ``sample_seconds`` the cost of
    one sample (:func:`seconds_per_sample` of the tuning). Returns the number of samples of one
    pass.
    """
    try:
        d = float(duration_s)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a duration in seconds, got {duration_s!r}") from None
    if not (math.isfinite(d) and d > 0):
        raise InputError(f"{name} must be positive and finite, got {d:g} s")
    n = d / float(Ts_s)
    check_budget(n * bytes_per_sample, n * passes * float(sample_seconds),
                 f"{name} {d:g} s ({n:.3g} samples of {float(Ts_s) * 1e6:g} us"
                 + (f", {passes} runs" if passes > 1 else "") + ")")
    return int(round(n))


def check_scan_budget(n_samples_total, n_samples_longest, what, sample_seconds=SECONDS_PER_SAMPLE):
    """Refuse a scan whose simulated samples (all, and in its longest segment) are over the budget."""
    check_budget(float(n_samples_longest) * BYTES_PER_SAMPLE, float(n_samples_total) * float(sample_seconds), what)


#: Most pixels the tip may cross per sample (a raster trace then still has half a sample per pixel).
MAX_PIXELS_PER_SAMPLE = 2.0


def max_line_rate_Hz(cols, Ts_s):
    """Fastest line rate at which the tip crosses at most :data:`MAX_PIXELS_PER_SAMPLE` pixels per
    sample: ``MAX_PIXELS_PER_SAMPLE / (2 cols Ts)``.

    A μ-path (and a raster line) runs at ``2 W f``. Faster, most pixels get no sample of their
    own (at ``--line-rate 1e6Hz`` a 500 nm μ-path is 2 samples), the scan degenerates and its
    figures mean nothing; up to this rate the stage's tracking error is what limits the image,
    which is what a fast raster is simulated for.
    """
    return MAX_PIXELS_PER_SAMPLE / (2.0 * int(cols) * float(Ts_s))


def check_line_rate(line_rate_Hz, cols, Ts_s, name="--line-rate"):
    """Refuse a line rate that is not positive and finite, or faster than :func:`max_line_rate_Hz`."""
    try:
        f = float(line_rate_Hz)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a frequency, got {line_rate_Hz!r}") from None
    if not (math.isfinite(f) and f > 0):
        raise InputError(f"{name} must be positive and finite, got {f:g} Hz")
    fmax = max_line_rate_Hz(cols, Ts_s)
    if f > fmax:
        raise InputError(f"{name} {f:g} Hz moves the tip {f / fmax * MAX_PIXELS_PER_SAMPLE:.3g} pixels per {float(Ts_s) * 1e6:g} us sample; "
                         f"at most {MAX_PIXELS_PER_SAMPLE:g}, i.e. {name} <= {fmax:.3g} Hz for {int(cols)} columns")
    return f


def scan_sample_counts(plan, timing, Ts_s):
    """``(total, longest)`` simulated samples of a scan: every target's move (at most its timeout),
    engage, pre-scan, scan and tip-up, and the longest single μ-path."""
    seg = plan.segments[:, 2] if plan.n_targets else np.zeros(0)
    return target_sample_counts(seg, plan.pixel_size_m[1], plan.size_m[0], timing, Ts_s)


def target_sample_counts(lengths_px, dx_m, width_m, timing, Ts_s):
    """``(total, longest)`` simulated samples of a scan of targets ``lengths_px`` pixels long
    (pixel width ``dx_m``, image width ``width_m``, which sets the scan speed): the count of
    :func:`scan_sample_counts`, known before the targets are ordered."""
    per_target = (timing.move_timeout_s + timing.engage_s + timing.tipup_s) / Ts_s + timing.prescan_samples \
        + timing.point_dwell_samples
    seg = np.asarray(lengths_px, float).reshape(-1)
    speed = timing.scan_speed_m_per_s(width_m)
    scan_samples = (seg - 1).clip(min=0) * dx_m / speed / Ts_s
    total = seg.size * per_target + float(np.sum(scan_samples))
    longest = max(timing.move_timeout_s / Ts_s, float(np.max(scan_samples)) if scan_samples.size else 0.0)
    return total, longest
