"""The paper's Fig. 4: FGM error against iterations, float and fixed point (``afmscan fgm-study --plot``)."""

from __future__ import annotations

import numpy as np

from ._lazy import pyplot
from .save import save_figure

__all__ = ["plot_fgm_study"]


def plot_fgm_study(path, panels, overwrite=False):
    """Fig. 4: error against iterations, float and each word size, with the Richter bound.

    ``panels`` is a list of ``(title, fgm_accuracy result)``; written atomically.
    """
    plt = pyplot()

    k = len(panels)
    fig, axs = plt.subplots(1, k, figsize=(5.2 * k, 4.2), squeeze=False, sharey=True)
    cmap = plt.get_cmap("viridis")
    ylo = 1.0
    for ax, (title, r) in zip(axs[0], panels):
        its = np.asarray(r["iterations"])
        Ws = sorted(r["fixed"], key=int)
        for i, W in enumerate(Ws):
            ax.semilogy(its, np.maximum(r["fixed"][W]["max"], 1e-17), "-",
                        color=cmap(0.15 + 0.8 * i / max(1, len(Ws) - 1)), lw=1.1, label=f"nw = {W}")
        ax.semilogy(its, np.maximum(r["float"]["max"], 1e-17), "--", color="tab:red", lw=1.6,
                    label="float64", zorder=5)
        ax.semilogy(its, r["richter_bound"]["max"], "-.", color="k", lw=1.0, label="Richter bound")
        lo = min(min(r["float"]["max"]), min(min(v["max"]) for v in r["fixed"].values()))
        ylo = min(ylo, max(lo / 3, 1e-14))
        ax.axvline(r["J_check"], color="tab:red", lw=0.8, ls=":")
        ax.axhline(r["tolerance_V"], color="0.5", lw=0.8, ls=":")
        ax.set_title(f"{title}\nκ = {r['kappa']:.0f}, bits needed at J={r['J_check']}: "
                     f"{r['bits_needed'] if r['bits_needed'] else '> ' + max(Ws, key=int)}", fontsize=9)
        ax.set_xlabel("FGM iterations J")
        ax.grid(True, which="both", alpha=0.25)
    axs[0, 0].set_ylim(ylo, 30)
    axs[0, 0].set_ylabel("max over QPs of ||ΔU_J − ΔU*||₂ [V]")
    axs[0, -1].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    save_figure(fig, path, dpi=130, overwrite=overwrite)
