"""System identification of a stage axis: FRF -> impulse response -> ERA -> model.

The pipeline of the paper's Section II (Braker & Pao):

1. measure the FRF by swept sines (:func:`afmscan.stage.swept_sine.swept_sine_frf` on a
   simulated stage, or read a measured file with :func:`afmscan.stage.frf_io.load_frf`);
2. remove the known input delay of ``n_d`` samples (:func:`remove_delay`);
3. obtain the impulse response (Markov parameters) by an inverse FFT of the FRF,
   interpolated onto a uniform frequency grid up to Nyquist (:func:`impulse_from_frf`);
4. realise it with the eigensystem realisation algorithm (ERA, Juang & Pappa 1985):
   Hankel matrix, singular values, truncation to the chosen order (:func:`era`,
   :func:`suggest_order`);
5. optionally refine the realised model against the FRF by least squares on its modal
   parameters (:func:`refine_modal_fit`): poles by Gauss-Newton, residues (B and C with
   A fixed) by linear least squares at every step (variable projection), relative
   error on the measured (log-spaced) frequencies;
6. realise the result in balanced coordinates (good conditioning for the MPC, see
   :mod:`afmscan.stage.realization`) and add the delay back as the shift register of
   eq. (1) (:class:`~afmscan.stage.axis.AxisModel`).

:func:`identify_axis` runs steps 2-6; :func:`identify_simulated` runs the whole chain
on the truth plant of a model. Steps 2-4 live in :mod:`afmscan.stage.era`, step 5 in
:mod:`afmscan.stage.modal_fit`; their names are re-exported here.

References
----------
R. A. Braker and L. Y. Pao, "An application of the fast gradient method to model
predictive control of an AFM x-y stage", Section II and eq. (1). The ERA's and the
variable projection's references are in :mod:`afmscan.stage.era` and
:mod:`afmscan.stage.modal_fit`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from .axis import AxisModel, axis_modes, dc_gain
from .era import EraResult, _check_frf, era, impulse_from_frf, remove_delay, suggest_order
from .frf_io import MeasuredFRF, relative_error_stats
from .modal_fit import DEFAULT_BAND_HZ, _residue_refit, refine_modal_fit, stabilize
from .model import StageModel, assemble_stage
from .realization import balanced_realization
from .swept_sine import SweptSineResult, swept_sine_frf, sweep_frequencies
from .npxy100a import npxy100a
from .truth import truth_plant

# the steps' names are re-exported: ``afmscan.stage.ident`` is the pipeline's one entry
__all__ = [
    "EraResult", "Identification", "remove_delay", "impulse_from_frf", "era", "suggest_order",
    "stabilize", "refine_modal_fit", "identify_axis", "identify_simulated", "compare_resonances",
    "with_axis", "DEFAULT_BAND_HZ",
    "SweptSineResult", "swept_sine_frf", "sweep_frequencies",
]


# --------------------------------------------------------------------------- results

@dataclass(frozen=True)
class Identification:
    """An identified stage axis and how well it fits the FRF it came from.

    Attributes
    ----------
    axis : AxisModel
        The identified axis: balanced, stable, strictly proper delay-free part plus the
        input delay (shift register of eq. 1).
    frf : MeasuredFRF
        The FRF it was identified from (delay included).
    era : EraResult
        The ERA realisation before refinement (delay-free).
    era_axis : AxisModel
        The stabilised ERA model as an axis (for comparison with the refined one).
    error : dict
        :func:`~afmscan.stage.frf_io.relative_error_stats` of ``axis`` against ``frf``
        over ``band_Hz``.
    era_error : dict
        The same for ``era_axis``.
    refined : bool
        Whether the least-squares refinement was applied.
    band_Hz : tuple of float
        Band of the fit and of the error statistics, Hz.
    n_impulse : int
        Length of the impulse response given to the ERA, samples.
    """

    axis: AxisModel
    frf: MeasuredFRF
    era: EraResult
    era_axis: AxisModel
    error: dict
    era_error: dict
    refined: bool
    band_Hz: tuple
    n_impulse: int

    def modes(self):
        """Natural frequency (Hz) and damping ratio of each pole (pair), by frequency."""
        return [{"frequency_Hz": float(f), "damping": float(z)}
                for f, z in axis_modes(self.axis.A, self.axis.Ts_s)]

    def dc_gain(self):
        """DC gain of the identified axis, sensor V per control V."""
        return float(dc_gain(self.axis.A, self.axis.B, self.axis.C)[0, 0])

    def stage_model(self, du_max_V=0.198, u_max_V=10.0, sensor_m_per_V=5e-6) -> StageModel:
        """The identified axis as a one-axis :class:`~afmscan.stage.model.StageModel`.

        Write it with :func:`~afmscan.stage.model.save_model`; combine axes identified
        separately with :func:`~afmscan.stage.model.assemble_stage`.
        """
        return assemble_stage([self.axis], du_max_V, u_max_V, sensor_m_per_V)

    def summary(self, n_singular_values=30):
        """A JSON-ready summary (what ``afmscan identify --json`` prints)."""
        p = np.linalg.eigvals(self.axis.A)
        sv = self.era.singular_values
        return {
            "axis": self.axis.name,
            "order": self.axis.order,
            "delay_samples": self.axis.delay_samples,
            "Ts_s": self.axis.Ts_s,
            "band_Hz": [float(b) for b in self.band_Hz],
            "median_rel_error": self.error["median_rel_error"],
            "max_rel_error": self.error["max_rel_error"],
            "n_points": self.error["n_points"],
            "era_median_rel_error": self.era_error["median_rel_error"],
            "era_max_rel_error": self.era_error["max_rel_error"],
            "refined": self.refined,
            "dc_gain": self.dc_gain(),
            "modes": self.modes(),
            "max_pole_magnitude": float(np.max(np.abs(p))),
            "stable": bool(np.max(np.abs(p)) < 1.0),
            "strictly_proper": True,
            "singular_values": [float(s) for s in sv[:n_singular_values]],
            "suggested_order": suggest_order(sv),
            "hankel_size": [self.era.n_rows, self.era.n_cols],
            "n_impulse": self.n_impulse,
        }

def _balanced_axis(name, A, B, C, delay, Ts, description):
    """Balance (A, B, C), dropping modes too weak to be balanced (non-minimal)."""
    Ab, Bb, Cb, hsv = balanced_realization(A, B, C)
    keep = hsv > hsv[0] * 1e-12
    if not np.all(keep):
        n = int(keep.sum())
        Ab, Bb, Cb = Ab[:n, :n], Bb[:n], Cb[:, :n]
    return AxisModel(name, Ab, Bb, Cb, delay, Ts, description)

# ----------------------------------------------------------------- the whole thing

def identify_axis(frf, order=12, delay_samples=10, *, Ts_s=None, name="x", band_Hz=DEFAULT_BAND_HZ,
                  refine=True, n_impulse=8192, hankel_size=None, out_of_band_weight=0.1):
    """Identify one stage axis from its FRF (paper Section II): delay removal, inverse
    FFT, ERA, truncation, optional least-squares refinement, balancing, delay added back.

    Parameters
    ----------
    frf : MeasuredFRF
        Measured (or swept-sine simulated) FRF, control V to sensor V, delay included.
    order : int or "auto", optional
        Order of the delay-free part (the paper: 12 for x, 16 for y); "auto" takes
        :func:`suggest_order` of the Hankel singular values.
    delay_samples : int, optional
        Known input delay ``n_d`` (>= 1; the paper: 10 at 25 kHz). The delay-free part
        is strictly proper (D = 0) whatever ``n_d`` is.
    Ts_s : float, optional
        Sample period, seconds; default ``frf.Ts_s``.
    name : str, optional
        Axis name of the result.
    band_Hz : (float, float), optional
        Band of the fit (full weight) and of the reported error statistics.
    refine : bool, optional
        Apply :func:`refine_modal_fit` (recommended; without it the ERA model is only
        stabilised and its residues refitted if it had unstable poles).
    n_impulse : int, optional
        Length of the impulse response for the ERA (see :func:`impulse_from_frf`).
    hankel_size : int, optional
        Rows and columns of the Hankel matrix (see :func:`era`).
    out_of_band_weight : float, optional
        See :func:`refine_modal_fit`.

    Returns
    -------
    Identification

    References
    ----------
    Braker & Pao, Section II and eq. (1); Juang & Pappa 1985.
    """
    if not isinstance(frf, MeasuredFRF):
        raise InputError("frf must be a MeasuredFRF (see afmscan.stage.frf_io.load_frf)")
    Ts = float(Ts_s) if Ts_s is not None else frf.Ts_s
    f, G = _check_frf(frf.freqs_Hz, frf.response, Ts)
    if int(delay_samples) != delay_samples or delay_samples < 1:
        raise InputError(f"delay_samples must be an integer >= 1 (the shift register of eq. 1), "
                         f"got {delay_samples!r}")
    nd = int(delay_samples)
    if not (order == "auto" or (isinstance(order, (int, np.integer)) and order >= 1)):
        raise InputError(f"order must be a positive integer or 'auto', got {order!r}")
    b0, b1 = (float(v) for v in band_Hz)
    if not 0 <= b0 < b1:
        raise InputError(f"band_Hz must be (low, high) with 0 <= low < high, got {band_Hz!r}")
    if not np.any((f >= b0) & (f <= b1)):
        raise InputError(f"no FRF points inside the band {b0:g}-{b1:g} Hz")
    band = (b0, b1)

    H = remove_delay(f, G, nd, Ts)
    h = impulse_from_frf(f, H, Ts, n_impulse)
    if order == "auto":
        order = suggest_order(era(h, 1, hankel_size, hankel_size).singular_values)
    er = era(h, order, hankel_size, hankel_size)
    A, B, C = er.A, er.B, er.C
    if np.max(np.abs(np.linalg.eigvals(A))) >= 0.9999:
        A, B, C = _residue_refit(np.asarray(A), f, G, Ts, nd, band, out_of_band_weight)
    era_axis = _balanced_axis(name, A, B, C, nd, Ts, "ERA (Juang & Pappa 1985)")
    if refine:
        Ar, Br, Cr = refine_modal_fit(A, B, C, f, G, Ts, nd, band, out_of_band_weight)
        axis = _balanced_axis(name, Ar, Br, Cr, nd, Ts, "ERA + least-squares refinement")
    else:
        axis = era_axis
    err = relative_error_stats(axis.frequency_response(f), G, f, band)
    era_err = relative_error_stats(era_axis.frequency_response(f), G, f, band)
    return Identification(axis, frf, er, era_axis, err, era_err, bool(refine), band, int(n_impulse))


def with_axis(model, axis):
    """``model`` with ``axis`` added, or replacing the axis of the same name.

    This is how axes identified one at a time become one multi-axis model of eq. (1)
    (e.g. an identified y axis added to a model holding the identified x axis); the
    limits (``du_max_V``, ``u_max_V``, ``sensor_m_per_V``) are those of ``model``.

    Parameters
    ----------
    model : StageModel
    axis : AxisModel
        Must have the sample period of ``model``.

    Returns
    -------
    StageModel
    """
    if not isinstance(model, StageModel) or not isinstance(axis, AxisModel):
        raise InputError("with_axis needs a StageModel and an AxisModel")
    if axis.Ts_s != model.Ts_s:
        raise InputError(f"the axis has Ts = {axis.Ts_s:g} s but the model {model.Ts_s:g} s")
    axes = [axis if a.name == axis.name else a for a in model.axes]
    if axis.name not in model.axis_names:
        axes.append(axis)
    return assemble_stage(axes, model.du_max_V, model.u_max_V, model.sensor_m_per_V)


def compare_resonances(identified, reference, zeta_max=0.3):
    """Match each lightly damped mode of ``reference`` to the nearest one of ``identified``.

    Parameters
    ----------
    identified, reference : AxisModel
    zeta_max : float, optional
        Modes with damping ratio below this are "lightly damped".

    Returns
    -------
    list of dict
        Per reference mode: ``reference_Hz``, ``reference_damping``, ``identified_Hz``,
        ``identified_damping``, ``rel_error`` (relative frequency error).
    """
    ref = [(f, z) for f, z in axis_modes(reference.A, reference.Ts_s) if z < zeta_max]
    idm = [(f, z) for f, z in axis_modes(identified.A, identified.Ts_s) if z < zeta_max]
    out = []
    for f, z in ref:
        if idm:
            fi, zi = min(idm, key=lambda m: abs(m[0] - f))
            out.append({"reference_Hz": float(f), "reference_damping": float(z),
                        "identified_Hz": float(fi), "identified_damping": float(zi),
                        "rel_error": float(abs(fi - f) / f)})
        else:
            out.append({"reference_Hz": float(f), "reference_damping": float(z),
                        "identified_Hz": None, "identified_damping": None, "rel_error": None})
    return out


def identify_simulated(model=None, axis="x", order=None, delay_samples=None, seed=0,
                       truth_config=None, **sweep_kw):
    """Swept sine on the truth plant of ``model``, then :func:`identify_axis`.

    Parameters
    ----------
    model : StageModel, optional
        Control model whose truth plant is measured; default the built-in NPXY100A.
    axis : str, optional
        Which axis to measure.
    order : int, optional
        Identified order; default the model's order for that axis.
    delay_samples : int, optional
        Known delay; default the model's.
    seed : int, optional
        Seed of the truth plant's drift and noise.
    truth_config : TruthConfig, optional
    **sweep_kw
        Passed to :func:`~afmscan.stage.swept_sine.swept_sine_frf`.

    Returns
    -------
    identification : Identification
    sweep : SweptSineResult
    truth : TruthPlant
    """
    model = model if model is not None else npxy100a()
    ref = model.axis(axis)
    truth = truth_plant(model, truth_config)
    sweep = swept_sine_frf(truth, axis=axis, seed=seed, **sweep_kw)
    ident = identify_axis(sweep.frf, order if order is not None else ref.order,
                          delay_samples if delay_samples is not None else ref.delay_samples,
                          name=ref.name)
    return ident, sweep, truth
