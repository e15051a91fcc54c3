"""Step-response figure in the style of the paper's Figs. 5-7."""

from __future__ import annotations


import numpy as np
from ._lazy import pyplot
from .save import save_figure

__all__ = ["plot_step"]


def plot_step(path, results, amplitude_m, axes, du_max_V, rel_fraction=0.01, overwrite=False):
    """Output and input against time for each stepped axis and controller.

    Parameters
    ----------
    path : str
        Image file, written atomically.
    results : dict of {label: ClosedLoopResult}
        E.g. ``{"MPC (FGM)": ..., "saturated linear": ...}``; the first is drawn solid.
    amplitude_m : float
    axes : sequence of str
    du_max_V : float
        Drawn as the constraint bound on the Delta-u panel.
    """
    plt = pyplot()

    axes = list(axes)
    fig, ax = plt.subplots(3, len(axes), figsize=(6.2 * len(axes), 8), sharex=True, squeeze=False)
    styles = ["-", "--", ":"]
    colors = ["k", "tab:purple", "tab:blue"]
    for j, name in enumerate(axes):
        band = rel_fraction * abs(amplitude_m) * 1e6
        ax[0, j].axhspan(amplitude_m * 1e6 - band, amplitude_m * 1e6 + band, color="0.85",
                         label=f"{rel_fraction:.0%} band")
        for i, (label, res) in enumerate(results.items()):
            k = res.axis_names.index(name)
            t_ms = res.t_s * 1e3
            y = np.clip(res.y_m[:, k] * 1e6, -5 * abs(amplitude_m) * 1e6, 5 * abs(amplitude_m) * 1e6)
            ax[0, j].plot(t_ms, y, styles[i % 3], color=colors[i % 3], lw=1.3, label=label)
            ax[1, j].plot(t_ms, res.u_V[:, k], styles[i % 3], color=colors[i % 3], lw=1.1)
            ax[2, j].plot(t_ms, res.du_V[:, k], styles[i % 3], color=colors[i % 3], lw=1.1)
        ax[0, j].plot(t_ms, res.r_m[:, k] * 1e6, color="tab:green", lw=0.8, label="setpoint")
        for s in (-1, 1):
            ax[2, j].axhline(s * du_max_V, color="tab:red", lw=0.8, ls=":")
        ax[0, j].set_title(f"{name} axis, {amplitude_m * 1e6:g} um step")
        ax[0, j].set_ylabel("position [um]")
        ax[1, j].set_ylabel("u [V]")
        ax[2, j].set_ylabel("du [V/sample]")
        ax[2, j].set_xlabel("time [ms]")
        for r in range(3):
            ax[r, j].grid(True, alpha=0.3)
        ax[0, j].legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path, dpi=110, overwrite=overwrite)
    return path
