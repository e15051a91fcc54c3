"""Table I as a figure: settling time and kappa(H) against gamma (``afmscan tune --plot``)."""

from __future__ import annotations

import numpy as np

from ._lazy import pyplot
from .save import save_figure

__all__ = ["plot_tune_table"]


def plot_tune_table(path, rows, title="", overwrite=False):
    """Table I as a figure: settling time (exact QP and FGM J_max) and kappa against gamma."""

    plt = pyplot()

    Ns = sorted({r["N"] for r in rows})
    axes = sorted({a for r in rows for a in r.get("settle_time_s", {})})
    fig, ax = plt.subplots(1, len(axes) + 1, figsize=(4.6 * (len(axes) + 1), 3.8), squeeze=False)
    colors = plt.get_cmap("tab10")
    for i, n in enumerate(Ns):
        rr = sorted((r for r in rows if r["N"] == n and r.get("kappa") is not None), key=lambda r: r["gamma"])
        g = [r["gamma"] for r in rr]
        for j, a in enumerate(axes):
            ex = [r["settle_time_s"][a] * 1e3 if r["settled"][a] else np.nan for r in rr]
            fg = [r["fgm"]["settle_time_s"][a] * 1e3 if r["fgm"]["settled"][a] else np.nan for r in rr]
            ax[0, j].semilogx(g, ex, "o-", color=colors(i), label=f"N = {n}, exact QP")
            ax[0, j].semilogx(g, fg, "x--", color=colors(i), alpha=0.7,
                              label=f"N = {n}, FGM J={rr[0]['J_max'] if rr else 20}")
        ax[0, -1].loglog(g, [r["kappa"] for r in rr], "o-", color=colors(i), label=f"N = {n}")
    for j, a in enumerate(axes):
        ax[0, j].set_title(f"{a} axis: 1 % settling time")
        ax[0, j].set_xlabel("γ  (R = γ I)")
        ax[0, j].set_ylabel("settle time [ms]")
        ax[0, j].grid(True, which="both", alpha=0.3)
    ax[0, 0].legend(fontsize=7)
    ax[0, -1].set_title("condition number κ(H)")
    ax[0, -1].set_xlabel("γ  (R = γ I)")
    ax[0, -1].grid(True, which="both", alpha=0.3)
    ax[0, -1].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=130, overwrite=overwrite)
