"""Figures of ``afmscan compare``: quality against time with the Pareto front, and example images."""

from __future__ import annotations

import numpy as np

from ._lazy import pyplot
from .save import save_figure

__all__ = ["plot_compare", "plot_examples"]

_MARKERS = "os^vD<>PXh*p"


def plot_compare(path, rows, title="", overwrite=False):
    """PSNR and SSIM against scan time (log scale): one marker per pattern, the equal-time
    raster of every case (grey), the full raster (black star), the Pareto front of PSNR
    against time (dashed step line through the circled cases).

    Parameters
    ----------
    path : str
    rows : list of dict
        :attr:`afmscan.imaging.compare.CompareResult.rows`.
    """
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2))
    pats = []
    for r in rows:
        if r["pattern"] not in pats and r["pattern"] != "raster":
            pats.append(r["pattern"])
    cmap = plt.get_cmap("tab20")
    for ax, q, rq, name in ((axes[0], "psnr_db", "raster_psnr_db", "PSNR [dB]"), (axes[1], "ssim", "raster_ssim", "SSIM")):
        sub = sorted((r for r in rows if r["pattern"] != "raster"), key=lambda r: r["time_s"])
        if sub:
            ax.plot([r["time_s"] for r in sub], [r[rq] for r in sub], "x:", color="0.55", ms=5,
                    label="raster in the same time")
        for i, p in enumerate(pats):
            rr = [r for r in rows if r["pattern"] == p]
            sizes = [30 + 120 * r["fraction"] for r in rr]
            ax.scatter([r["time_s"] for r in rr], [r[q] for r in rr], s=sizes, marker=_MARKERS[i % len(_MARKERS)],
                       color=cmap(i % 20), label=p, zorder=3, edgecolors="k", linewidths=0.4)
        ras = [r for r in rows if r["pattern"] == "raster"]
        if ras:
            ax.scatter([r["time_s"] for r in ras], [r[q] for r in ras], marker="*", s=180, color="k",
                       label="full raster", zorder=4)
        if q == "psnr_db":
            front = sorted((r for r in rows if r.get("pareto")), key=lambda r: r["time_s"])
            if front:
                ax.step([r["time_s"] for r in front], [r[q] for r in front], where="post", ls="--", color="crimson",
                        lw=1.2, label="Pareto front", zorder=2)
                ax.scatter([r["time_s"] for r in front], [r[q] for r in front], s=220, facecolors="none",
                           edgecolors="crimson", linewidths=1.2, zorder=5)
        ax.set_xscale("log")
        ax.set_xlabel("scan time [s] (engage once for a path; every move, engage and tip-up for targets)")
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2, loc="best")
    axes[0].set_title("quality against time (marker size: fraction)")
    axes[1].set_title("SSIM against time")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi=120, overwrite=overwrite)


def plot_examples(path, rows, images, size_m, overwrite=False, max_panels=24):
    """A grid of reconstructions: the specimen, then one image per case (the raster too),
    each titled with its pattern, fraction, time and PSNR, on the specimen's colour scale."""
    plt = pyplot()
    z = images["specimen"]
    panels = [("specimen", z, "")]
    for r in rows:
        img = images.get(r["label"])
        if img is not None:
            panels.append((r["label"], img, f"{r['time_s']:.1f} s, {r['psnr_db']:.1f} dB"))
    # the equal-time raster of the fastest sub-sampled case, for the eye
    sub = [r for r in rows if r["pattern"] != "raster" and ("raster@" + r["label"]) in images]
    if sub:
        fast = min(sub, key=lambda r: r["time_s"])
        panels.append((f"raster in {fast['time_s']:.1f} s", images["raster@" + fast["label"]],
                       f"{fast['raster_psnr_db']:.1f} dB"))
    panels = panels[:max_panels]
    n = len(panels)
    cols = min(6, n)
    rws = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rws, cols, figsize=(2.6 * cols, 2.8 * rws), squeeze=False)
    lo, hi = np.percentile(z, [0.5, 99.5])
    ext = [0, size_m[0] * 1e6, size_m[1] * 1e6, 0]
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (name, img, sub_t) in zip(axes.ravel(), panels):
        ax.imshow(img, cmap="afmhot", vmin=lo, vmax=hi, extent=ext, interpolation="nearest")
        ax.set_title(name + ("\n" + sub_t if sub_t else ""), fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path, dpi=80, overwrite=overwrite)
