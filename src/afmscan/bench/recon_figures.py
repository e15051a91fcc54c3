"""The reconstruction benchmark's figures: median PSNR against the sampled fraction, and example
reconstructions."""

from __future__ import annotations


import numpy as np
from matplotlib.figure import Figure

from ..recon.api import BASELINES
from .recon_cases import PATTERNS


def quality_figure(result):
    """Median PSNR against the sampled fraction, one panel per size and pattern (a matplotlib Figure)."""
    med = result["summary"]["medians"]
    sizes = sorted({m["size"] for m in med})
    pats = [p for p in PATTERNS if any(m["pattern"] == p for m in med)]
    methods = result["config"]["methods"]
    fig = Figure(figsize=(5.2 * len(pats), 3.8 * len(sizes)), dpi=100)
    axes = fig.subplots(len(sizes), len(pats), squeeze=False)
    for i, s in enumerate(sizes):
        for j, p in enumerate(pats):
            ax = axes[i][j]
            for m in methods:
                pts = sorted((x["fraction"], x["psnr_db"]) for x in med
                             if x["size"] == s and x["pattern"] == p and x["method"] == m)
                if pts:
                    ls = "--" if m in BASELINES else "-"
                    ax.plot([a * 100 for a, _ in pts], [b for _, b in pts], ls, marker="o", ms=3,
                            label=m)
            ax.set_title(f"{p}, {s}x{s}" + (" (upsampled)" if any(
                r["upsampled"] for r in result["rows"] if r["size"] == s) else ""))
            ax.set_xlabel("sampled fraction (%)")
            ax.set_ylabel("median PSNR (dB)")
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def examples_figure(result):
    """The example reconstructions beside the full map (None without examples)."""
    ex = result.get("examples")
    if not ex:
        return None
    methods = result["config"]["methods"]
    pats = [p for p in PATTERNS if any(k[0] == p for k in ex["recon"])]
    truth = ex["truth"] * 1e9
    lo, hi = np.percentile(truth, [0.5, 99.5])
    ncol = len(methods) + 1
    fig = Figure(figsize=(2.1 * ncol, 2.3 * len(pats) + 0.4), dpi=100)
    axes = fig.subplots(len(pats), ncol, squeeze=False)
    for i, p in enumerate(pats):
        axes[i][0].imshow(truth, cmap="afmhot", vmin=lo, vmax=hi, interpolation="nearest")
        axes[i][0].set_title(f"full ({p} row)", fontsize=8)
        for j, m in enumerate(methods, 1):
            ax = axes[i][j]
            if (p, m) in ex["recon"]:
                img, psnr = ex["recon"][(p, m)]
                ax.imshow(img * 1e9, cmap="afmhot", vmin=lo, vmax=hi, interpolation="nearest")
                ax.set_title(f"{m}\n{p} {psnr:.1f} dB", fontsize=8)
        for ax in axes[i]:
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(f"{ex['image']} {ex['size']}x{ex['size']}, {ex['fraction']:.0%} sampled", fontsize=9)
    fig.tight_layout()
    return fig
