"""The stage frequency-response figure in the style of the paper's Fig. 1."""

from __future__ import annotations

import numpy as np
from scipy import linalg

from ._lazy import pyplot
from .save import save_figure

__all__ = ["plot_stage_frf"]


def _zeros_poles_s(axis):
    """Zeros and poles of an axis' delay-free part, mapped to (frequency Hz, zeta)."""
    n = axis.order
    # invariant zeros: finite generalised eigenvalues of the Rosenbrock pencil (avoids
    # forming polynomial coefficients, which are badly conditioned for these models)
    M = np.block([[axis.A, axis.B], [axis.C, np.zeros((1, 1))]])
    N = np.zeros((n + 1, n + 1))
    N[:n, :n] = np.eye(n)
    z = linalg.eigvals(M, N)
    z = z[np.isfinite(z)]
    p = np.linalg.eigvals(axis.A)

    def modes(r):
        out = []
        for v in r:
            if v.imag < -1e-12 or abs(v) < 1e-9:   # skip conjugates and the z = 0 of a pure delay
                continue
            s = np.log(complex(v)) / axis.Ts_s
            out.append(abs(s) / (2 * np.pi))
        return np.array(sorted(out))

    return modes(z), modes(p)


def plot_stage_frf(path, model, truth=None, measured=None, f_range_Hz=(1.0, 12500.0),
                   error_band_Hz=None, model_label="model", overwrite=False):
    """Write a magnitude/phase figure per axis: model, truth plant and measurement.

    With ``error_band_Hz`` a third row shows the model's relative error against the
    measurement (the fit figure of ``afmscan identify``).

    Parameters
    ----------
    path : str or path-like
        Output image (``.png``, ``.pdf`` or ``.svg``), written atomically.
    model : StageModel
        The control model (dashed).
    truth : TruthPlant, optional
        Drawn solid.
    measured : dict of {axis name: MeasuredFRF}, optional
        Measured FRFs, drawn black.
    f_range_Hz : (float, float)
    error_band_Hz : (float, float), optional
        If given, add a row with ``|G_model - G_meas| / |G_meas|`` for axes with a
        measurement, the band shaded and its median in the legend.
    model_label : str, optional
        Legend label of the model curve.

    References
    ----------
    Braker & Pao, Fig. 1.
    """
    plt = pyplot()

    measured = measured or {}
    f = np.logspace(np.log10(f_range_Hz[0]), np.log10(f_range_Hz[1]), 800)
    n = model.n_inputs
    rows = 3 if error_band_Hz is not None else 2
    fig, axs = plt.subplots(rows, n, figsize=(6 * n, 3.25 * rows), sharex=True, squeeze=False)
    for k, ax_model in enumerate(model.axes):
        name = ax_model.name
        mag, ph = axs[0, k], axs[1, k]
        if name in measured:
            m = measured[name]
            mag.semilogx(m.freqs_Hz, 20 * np.log10(np.abs(m.response)), "k-", lw=1.6, label="measured")
            ph.semilogx(m.freqs_Hz, np.degrees(np.unwrap(np.angle(m.response))), "k-", lw=1.6)
        if truth is not None:
            Gt = truth.linear.axis(name).frequency_response(f)
            mag.semilogx(f, 20 * np.log10(np.abs(Gt)), "-", color="tab:blue", lw=1.0, label="truth plant")
            ph.semilogx(f, np.degrees(np.unwrap(np.angle(Gt))), "-", color="tab:blue", lw=1.0)
        G = ax_model.frequency_response(f)
        gdb = 20 * np.log10(np.abs(G))
        mag.semilogx(f, gdb, "--", color="tab:green", lw=1.6, label=model_label)
        ph.semilogx(f, np.degrees(np.unwrap(np.angle(G))), "--", color="tab:green", lw=1.6)
        fz, fp = _zeros_poles_s(ax_model)
        for freqs, marker, label in ((fp, "x", "poles"), (fz, "o", "zeros")):
            freqs = freqs[(freqs >= f_range_Hz[0]) & (freqs <= f_range_Hz[1])]
            mag.plot(freqs, np.interp(np.log(freqs), np.log(f), gdb), marker, ms=7, mfc="none",
                     color="tab:red" if marker == "x" else "tab:purple", label=label)
        mag.set_title(f"{name} axis ({ax_model.order} states + {ax_model.delay_samples} samples delay)")
        mag.set_ylabel("magnitude [dB] (sensor V / control V)")
        ph.set_ylabel("phase [deg]")
        axs[-1, k].set_xlabel("frequency [Hz]")
        if error_band_Hz is not None:
            err = axs[2, k]
            if name in measured:
                m = measured[name]
                e = np.abs(ax_model.frequency_response(m.freqs_Hz) - m.response) / np.abs(m.response)
                sel = (m.freqs_Hz >= error_band_Hz[0]) & (m.freqs_Hz <= error_band_Hz[1])
                med = np.median(e[sel]) if np.any(sel) else np.nan
                err.loglog(m.freqs_Hz, 100 * e, ".-", color="tab:green", lw=0.8, ms=3,
                           label=f"median {100 * med:.1f} % over {error_band_Hz[0]:g}-{error_band_Hz[1]:g} Hz")
                err.axvspan(error_band_Hz[0], error_band_Hz[1], color="0.9", zorder=0)
                err.legend(loc="upper left", fontsize=8)
            err.set_ylabel("relative error [%]")
            err.grid(True, which="both", alpha=0.3)
        mag.grid(True, which="both", alpha=0.3)
        ph.grid(True, which="both", alpha=0.3)
        mag.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=120, overwrite=overwrite)
    return path
