"""Figures of ``afmscan bench phase``: the 50 % curves per pattern and the recovery probability maps."""

from __future__ import annotations

import numpy as np

from ._lazy import pyplot
from .save import save_figure

__all__ = ["plot_phase_curves", "plot_phase_probability", "plot_phase_maps"]

_METHOD_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink",
                   "tab:olive", "tab:cyan", "tab:gray")


def _grid(n):
    cols = min(n, 2) if n <= 4 else 3
    rows = int(np.ceil(n / cols))
    return rows, cols


def plot_phase_curves(result, path, dpi=120, overwrite=False):
    """One panel per pattern: each method's fitted 50 % curve ρ50(δ), the Donoho–Tanner curve, the real maps.

    Parameters
    ----------
    result : dict
        From :func:`afmscan.bench.phase_bench.bench_phase`.
    path : str
        PNG to write (atomically, :func:`afmscan.viz.save.save_figure`).
    dpi : float
    overwrite : bool

    Returns
    -------
    str
        ``path``.

    Notes
    -----
    A real map of best-k-term sparsity ``ε = k/n`` sits on the hyperbola ``ρ = ε/δ``; it is
    drawn as a grey point where that hyperbola meets the Donoho–Tanner curve (``δ = D(ε)``),
    labelled with its name, and its hyperbola is drawn thin. A method serves the map from the
    δ where its curve rises above the hyperbola.
    """
    plt = pyplot()
    patterns = list(result["cases"])
    methods = list(result["config"]["methods"])
    rows, cols = _grid(len(patterns))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.4 * rows), squeeze=False, sharex=True, sharey=True)
    dt = result["dt_curve"]
    maps = result.get("maps") or []
    d_lo = min(0.01, min((c["delta"] for ms in result["cases"].values() for cs in ms.values() for c in cs
                          if c.get("delta")), default=0.01))
    for ax, pattern in zip(axes.ravel(), patterns):
        ax.plot(dt["delta"], dt["rho"], "k--", lw=1.6, label="Donoho–Tanner ℓ1 (Gaussian)")
        for j, m in enumerate(methods):
            colsm = result["cases"][pattern].get(m, [])
            pts = [(c["delta"], c["fit"]["rho50"]) for c in colsm if c.get("delta") and c["fit"]["rho50"] is not None]
            fam = result["families"][m]
            colour = _METHOD_COLOURS[j % len(_METHOD_COLOURS)]
            if pts:
                x, y = zip(*pts)
                ax.plot(x, y, "-o", ms=3, lw=1.3, color=colour, label=f"{m} ({fam})")
            else:
                ax.plot([], [], "-o", ms=3, color=colour, label=f"{m} ({fam}): no 50 % point")
        for i, mp in enumerate(maps):
            eps = mp["eps"]
            dd = np.linspace(max(eps, d_lo), 1.0, 200)
            ax.plot(dd, eps / dd, color="0.75", lw=0.5, zorder=0)
            x0 = mp["delta_dt"]
            y0 = eps / x0 if x0 > 0 else 0.0
            ax.plot([x0], [y0], "o", color="0.35", ms=3, zorder=3)
            ax.annotate(mp["name"], (x0, y0), xytext=(3, 4 + 6 * (i % 3)), textcoords="offset points", fontsize=6,
                        color="0.3")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_title(pattern)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    for ax in axes.ravel()[len(patterns):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("δ = m / n (fraction sampled)")
    for ax in axes[:, 0]:
        ax.set_ylabel("ρ = k / m (sparsity per sample)")
    cfg = result["config"]
    psnr = result.get("maps_psnr_db")
    fig.suptitle(f"50 % recovery, {cfg['n_side']}² px, {cfg['trials']} trials per cell"
                 + (f"\ngrey: real maps (best k-term DCT at {psnr:g} dB) where ρ = ε/δ meets Donoho–Tanner"
                    if maps else ""), fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path, dpi=dpi, overwrite=overwrite)


def plot_phase_probability(result, path, dpi=120, overwrite=False):
    """The empirical recovery probability over (δ, ρ): one map per pattern (rows) and method (columns).

    Cells not run (above a column's stop) show as failures; the fitted 50 % points and the
    Donoho–Tanner curve are drawn over each map. Returns ``path``.
    """
    plt = pyplot()
    patterns = list(result["cases"])
    methods = list(result["config"]["methods"])
    cfg = result["config"]
    fig, axes = plt.subplots(len(patterns), len(methods), figsize=(2.8 * len(methods), 2.6 * len(patterns)),
                             squeeze=False, sharex=True, sharey=True)
    dt = result["dt_curve"]
    im = None
    for i, pattern in enumerate(patterns):
        for j, m in enumerate(methods):
            ax = axes[i, j]
            cols = [c for c in result["cases"][pattern].get(m, []) if c.get("delta")]
            for c in cols:
                ran = c["cells"]
                targets = np.array([x["rho_target"] for x in ran])
                prob = np.array([x["successes"] / x["trials"] if x["ran"] and x["trials"] else 0.0 for x in ran])
                half_d = 0.5 * (cfg["delta_range"][1] - cfg["delta_range"][0]) / max(cfg["n_delta"] - 1, 1) or 0.02
                edges = np.concatenate([[targets[0] - 0.5 * (targets[1] - targets[0]) if targets.size > 1 else 0.0],
                                        0.5 * (targets[1:] + targets[:-1]),
                                        [targets[-1] + 0.5 * (targets[-1] - targets[-2]) if targets.size > 1 else 1.0]])
                x0 = c.get("delta_target", c["delta"])       # the grid's δ: cells tile; the fits sit at m/n
                im = ax.pcolormesh([x0 - half_d, x0 + half_d], edges, prob[:, None],
                                   vmin=0, vmax=1, cmap="viridis", shading="flat")
            pts = [(c["delta"], c["fit"]["rho50"]) for c in cols if c["fit"]["rho50"] is not None]
            if pts:
                x, y = zip(*pts)
                ax.plot(x, y, "w.", ms=3)
            ax.plot(dt["delta"], dt["rho"], "r--", lw=1.0)
            ax.set_xlim(0, 1)
            ax.set_ylim(0, 1)
            if i == 0:
                ax.set_title(f"{m} ({result['families'][m]})", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{pattern}\nρ = k/m", fontsize=8)
            if i == len(patterns) - 1:
                ax.set_xlabel("δ = m/n", fontsize=8)
            ax.tick_params(labelsize=7)
    if im is not None:
        fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.6, label="recovery probability")
    fig.suptitle(f"Recovery probability, {cfg['n_side']}² px, {cfg['trials']} trials per cell\n"
                 f"(red dashed: Donoho–Tanner; white: fitted 50 %)", fontsize=9)
    return save_figure(fig, path, dpi=dpi, overwrite=overwrite)


def plot_phase_maps(result, path, dpi=120, overwrite=False):
    """The fraction each real map needs: the Donoho–Tanner δ and, per pattern, the smallest δ column whose
    fitted 50 % curve (of each DCT-scored method) lies above the map's ``ρ = ε/δ``.

    One row per map (sorted by ``ε``), δ on the x axis. Returns ``path``.
    """
    plt = pyplot()
    maps = sorted(result.get("maps") or [], key=lambda m: m["eps"])
    pairs = sorted({(p, m) for mp in maps for p, ms in mp["serves_from"].items() for m in ms})
    fig, ax = plt.subplots(figsize=(9.5, 1.2 + 0.32 * max(len(maps), 1)))
    y = np.arange(len(maps))
    ax.plot([mp["delta_dt"] for mp in maps], y, "kD", ms=5, label="Donoho–Tanner (Gaussian, asymptotic)")
    markers = "os^v<>phX*"
    patterns = sorted({p for p, _ in pairs})
    methods = sorted({m for _, m in pairs})
    n = max(len(pairs), 1)
    for k, (p, m) in enumerate(pairs):
        xs = [mp["serves_from"][p][m] for mp in maps]
        yy = [yi + 0.5 * (k - (n - 1) / 2) / n for yi, x in zip(y, xs) if x is not None]
        xx = [x for x in xs if x is not None]
        colour = _METHOD_COLOURS[patterns.index(p) % len(_METHOD_COLOURS)]
        ax.plot(xx, yy, markers[methods.index(m) % len(markers)], color=colour, ms=5, mfc="none", label=f"{p} + {m}")
        missed = [yi + 0.5 * (k - (n - 1) / 2) / n for yi, x in zip(y, xs) if x is None]
        ax.plot([1.02] * len(missed), missed, "x", color=colour, ms=4)
    ax.set_yticks(y)
    ax.set_yticklabels([f"{mp['name']} (ε {mp['eps']:.3g})" for mp in maps], fontsize=7)
    ax.set_xlim(0, 1.05)
    ax.set_xlabel("δ = m / n: smallest fraction whose 50 % curve serves the map (x at 1.02: none)", fontsize=8)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    cfg = result["config"]
    ax.set_title(f"Real maps, best k-term DCT at {result.get('maps_psnr_db', 30):g} dB; synthetic grid "
                 f"{cfg['n_side']}² px", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path, dpi=dpi, overwrite=overwrite)
