"""``afmscan identify`` as a library call: an FRF file or a simulated swept sine in, an
identified axis, a stage model and a report out.

The defaults for a measured file are the paper's: 12 states for the delay-free part,
``n_d = 10`` samples of delay, ``Ts = 40 us`` when the file carries none (NPXY100A at
25 kHz). With a simulated sweep they are the stage model's own order and delay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._shared.errors import InputError
from .frf_io import MeasuredFRF, load_frf
from .ident import DEFAULT_BAND_HZ, compare_resonances, identify_axis, with_axis
from .model import StageModel, load_model
from .npxy100a import DELAY_SAMPLES, TS_S
from .._shared.budget import check_budget
from .._shared.validate import check_positive
from .swept_sine import swept_sine_frf
from .truth import truth_plant

__all__ = ["IdentifyJob", "identify_job", "DEFAULT_ORDER"]

#: Order of the delay-free part identified from a measured file (the paper's x axis).
DEFAULT_ORDER = 12


@dataclass(frozen=True)
class IdentifyJob:
    """What :func:`identify_job` produced.

    Attributes
    ----------
    identification : Identification
    frf : MeasuredFRF
        The FRF the axis was fitted to (measured, or the simulated sweep's).
    model : StageModel
        The identified axis alone (limits of the base model).
    merged : StageModel
        ``model``, or the ``merge`` model with the axis added or replaced.
    truth : TruthPlant or None
        The plant that was swept (simulated runs only).
    report : dict
        The identification summary, its source, and (simulated runs) the resonances
        recovered against the model's.
    """

    identification: object
    frf: MeasuredFRF
    model: StageModel
    merged: StageModel
    truth: object
    report: dict


def _order(order):
    if order is None or order == "auto":
        return order
    try:
        return int(str(order).strip())
    except ValueError:
        raise InputError(f"--order must be a positive integer or 'auto', got {order!r}") from None


def _check_size(order, delay_samples):
    """The identified axis has order + delay states; its matrices (A, B, C, the MPC built on it later)
    grow with their square: refuse sizes over the memory budget before the fit."""
    try:
        d = int(delay_samples)
    except (TypeError, ValueError, OverflowError):
        return                           # identify_axis reports a bad delay in its own words
    n = (int(order) if isinstance(order, int) else 0) + max(d, 0)
    # A of the axis and of the stage (n^2 float64 each) and the condensed MPC later (~260 B x n x N^2
    # at N = 12: 37 kB x n): the model alone must leave room for that
    check_budget(16.0 * n * n + 40e3 * n, 0, f"--order {order} --delay {delay_samples} ({n} states)")


def identify_job(base, frf_path=None, *, simulate=False, axis="x", seed=0, order=None, delay_samples=None,
                 channel="G_uz2stage", Ts_s=None, band_Hz=DEFAULT_BAND_HZ, refine=True, merge_path=None):
    """Identify one axis from a measured FRF file, or from a swept sine on ``base``'s truth plant.

    Parameters
    ----------
    base : StageModel
        Gives the limits of the identified model and, with ``simulate``, the plant swept.
    frf_path : str, optional
        JSON (the shared data's layout) or ``freq_Hz,re,im`` CSV; exclusive with ``simulate``.
    simulate : bool
    axis : str
        Name of the identified axis (with ``simulate``: the axis swept).
    seed : int
        Seed of the truth plant's drift and noise (``simulate``).
    order : int or "auto", optional
        Default :data:`DEFAULT_ORDER` for a file, the model's order with ``simulate``.
    delay_samples : int, optional
        Default 10 for a file, the model's with ``simulate``.
    channel : str
        Channel of a JSON FRF file.
    Ts_s : float, optional
        Sample period when the file has none (default 40 us); overrides the file's.
    band_Hz : (float, float)
        Fit and error band.
    refine : bool
        Least-squares refinement after the ERA.
    merge_path : str, optional
        Model file to which the axis is added (or in which it replaces the axis of that name).

    Returns
    -------
    IdentifyJob
    """
    if simulate == bool(frf_path):
        raise InputError("give either an FRF file or --simulate (not both)")
    if Ts_s is not None:
        Ts_s = check_positive(Ts_s, "--ts", "s")
        if simulate:
            raise InputError("--ts is the sample period of an FRF file; with --simulate the stage model's is used")
    order = _order(order)
    truth = ref = None
    if simulate:
        ref = base.axis(axis)
        truth = truth_plant(base)
        order = ref.order if order is None else order
        delay_samples = ref.delay_samples if delay_samples is None else delay_samples
        _check_size(order, delay_samples)        # before the sweep is simulated
        sweep = swept_sine_frf(truth, axis=axis, seed=seed)
        frf = sweep.frf
        source = {"simulated": True, "axis": axis, "seed": seed,
                  "n_frequencies": int(frf.freqs_Hz.size), "f_min_Hz": float(frf.freqs_Hz[0]),
                  "f_max_Hz": float(frf.freqs_Hz[-1]), "duration_s": sweep.duration_s,
                  "max_du_V": sweep.max_du_V, "max_u_V": sweep.max_u_V,
                  "du_max_V": truth.config.du_max_V, "u_max_V": truth.config.u_max_V}
    else:
        frf = load_frf(frf_path, channel)
        Ts_file = frf.Ts_s
        Ts = Ts_s if Ts_s else (Ts_file if Ts_file else TS_S)
        frf = MeasuredFRF(frf.freqs_Hz, frf.response, Ts, frf.channel)
        order = DEFAULT_ORDER if order is None else order
        delay_samples = DELAY_SAMPLES if delay_samples is None else delay_samples
        source = {"simulated": False, "file": frf_path, "channel": channel,
                  "Ts_from": "file" if (Ts_file and not Ts_s) else ("--ts" if Ts_s else "default 40 us")}
    _check_size(order, delay_samples)
    ident = identify_axis(frf, order, delay_samples, name=axis, band_Hz=band_Hz, refine=refine)
    report = ident.summary()
    report["source"] = source
    if ref is not None:
        report["resonances"] = compare_resonances(ident.axis, ref)
        errs = [r["rel_error"] for r in report["resonances"] if r["rel_error"] is not None]
        report["max_resonance_rel_error"] = max(errs) if errs else None
    single = ident.stage_model(base.du_max_V, base.u_max_V, base.sensor_m_per_V)
    merged = with_axis(load_model(merge_path), ident.axis) if merge_path else single
    report["model_axes"] = list(merged.axis_names)
    return IdentifyJob(ident, frf, single, merged, truth, report)


def singular_value_ratios(report, n=None):
    """The Hankel singular values of a report relative to the first (for display)."""
    sv = np.asarray(report["singular_values"], float)
    n = 2 * report["order"] + 2 if n is None else n
    return sv[:n] / sv[0]
