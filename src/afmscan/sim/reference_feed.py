"""How a scan feeds a reference it knows in advance to the closed loop: preview and lead.

A continuous path, a raster and a μ-path's ramps are known before they are scanned, so the
controller can be given more than the current setpoint ``r(k)``:

* **preview** (:mod:`afmscan.control.preview`): at every sample the QP's linear term gets
  the next ``N`` increments of the reference, ``Phi xi_e - Psi delta`` (the linear law
  ``-K xi_e + K_delta delta``). That is what the MPC's horizon can use of the future. With
  the default horizon (N = 4, shorter than the stage's 10-sample delay) the moves of the
  horizon reach the output only after it, so the preview amounts to tracking ``r(k + N)``:
  it cuts a ramp's lag by N samples, 52.4 to 48.4 on x, 66.2 to 62.2 on y.
* **lead** (the dynamically consistent part): the reference is fed ``L_a`` samples early on
  axis ``a``, ``r(k + L_a)`` (linear interpolation between samples; the first point is held
  before the start and the last after the end), where ``L_a`` is the lag of the nominal
  closed loop behind a ramp (:func:`afmscan.control.preview.ramp_lag_samples`, with the
  preview gain when the preview is on). That lag is the mean delay of the closed loop from
  reference to output, so the lead makes the steady-speed error of a ramp vanish on the
  design model; on a curved path the residual is of second order, ``a m2 / 2`` with ``m2``
  the impulse response's second central moment (-98 samples² on x, 145 on y:
  :func:`afmscan.control.preview.closed_loop_moments`), well under a nanometre for these
  paths at 1 Hz. It needs no model inversion (nothing amplifies the truth plant's
  unmodelled resonances) and costs nothing per sample. The saturated linear law gets the
  same lead and preview as the MPC (the same nominal law, so the same lag): the comparison
  stays fair.

Tracking errors are always measured against the reference itself, ``r(k)``, not the fed one.
Target scans feed their point dwells and settling moves as they are (a constant setpoint:
zero increments); only their ramps are fed early.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from ..control.preview import ramp_lag_samples

__all__ = ["ReferenceFeed", "feed_window", "NO_FEED", "PREVIEW_AND_LEAD"]


@dataclass(frozen=True)
class ReferenceFeed:
    """What a scan gives the controller of a reference it knows ahead (module docstring).

    Both are off by default: measured on the shipped grating (raster, lines, zigzag, spiral,
    μ-path at 1 and 10 Hz; docs/patterns.md) the lead cuts the tracking error RMS 13-66 times
    and the lag to under a sample at the same scan time, but the images are not better on
    every pattern (the samples are binned at their *measured* positions, so a lagging stage
    mostly shifts them along the path): some lose up to 0.3 dB, and the default
    reconstruction's selection flips on one. Turn them on to have the stage where the plan
    says (``ReferenceFeed(True, True)``, ``--preview --lead``).

    Attributes
    ----------
    preview : bool
        The next ``N`` setpoints enter the QP's linear term (and the linear law), default off.
    lead : bool
        Feed the reference early by the nominal closed loop's lag, default off.
    """

    preview: bool = False
    lead: bool = False

    def __post_init__(self):
        for k in ("preview", "lead"):
            if not isinstance(getattr(self, k), (bool, np.bool_)):
                raise InputError(f"ReferenceFeed.{k} must be True or False")

    @property
    def active(self):
        return bool(self.preview or self.lead)

    def lead_samples(self, controller):
        """Per axis, how many samples early the reference is fed (0 without ``lead``)."""
        if not self.lead:
            return np.zeros(len(controller.axes))

        return np.array([ramp_lag_samples(a, self.preview) for a in controller.axes])

    def summary(self, controller):
        """The feed, for reports: flags, horizon and the lead per axis in samples."""
        return {"preview": bool(self.preview), "lead": bool(self.lead),
                "preview_samples": int(controller.config.horizon) if self.preview else 0,
                "lead_samples": {a.name: float(v) for a, v in zip(controller.axes, self.lead_samples(controller))}}


#: The reference fed as it comes (no preview, no lead): the default.
NO_FEED = ReferenceFeed(preview=False, lead=False)
#: Preview over the horizon and the lead (``--preview --lead``).
PREVIEW_AND_LEAD = ReferenceFeed(preview=True, lead=True)


def feed_window(reference_m, k0, k1, lookahead=0, lead=None):
    """The setpoints fed for samples ``k0 .. k1 + lookahead - 1`` of a reference known ahead.

    Parameters
    ----------
    reference_m : ndarray (n, m)
        The reference, one row per sample.
    k0, k1 : int
        The block (``k0`` may be negative: before the reference starts, its first row).
    lookahead : int
        Extra rows after the block (the preview's next ``N`` setpoints).
    lead : array_like (m,), optional
        Samples each axis is fed early: row ``k`` is ``reference(k + lead_a)``, linearly
        interpolated; the first row is held before the start and the last after the end.

    Returns
    -------
    ndarray (k1 - k0 + lookahead, m)
    """
    ref = np.asarray(reference_m, float)
    n, m = ref.shape
    k = np.arange(int(k0), int(k1) + int(lookahead))
    if lead is None or not np.any(lead):
        return ref[np.clip(k, 0, n - 1)]
    out = np.empty((len(k), m))
    for a in range(m):
        t = np.clip(k + float(lead[a]), 0.0, n - 1.0)
        i0 = np.minimum(np.floor(t).astype(np.int64), n - 1)
        i1 = np.minimum(i0 + 1, n - 1)
        f = t - i0
        out[:, a] = ref[i0, a] * (1.0 - f) + ref[i1, a] * f
    return out
