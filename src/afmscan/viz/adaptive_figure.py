"""The figure of an adaptive scan's rounds: where each round's μ-paths went, and why.

Panels (heights in nm on one viridis scale, the specimen's 0.5-99.5 percentiles): the specimen with every μ-path
coloured by its round; for each round chosen from data, the intermediate estimate that chose it
with that round's μ-paths on top (earlier ones in white); the fixed μ-path plan of the same
budget on the specimen; the fixed plan's reconstruction and the adaptive one, with their PSNR,
SSIM and scan time.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from .rerun_blueprint import ROUND_COLOURS
from ._lazy import pyplot
from .save import save_figure
from .._shared.errors import InputError
from .._shared.fileio import write_bytes

__all__ = ["plot_rounds"]


def _colour(k):
    return tuple(c / 255 for c in ROUND_COLOURS[k % len(ROUND_COLOURS)])


def _paths(ax, segs, colour, lw=0.9, alpha=1.0):
    segs = np.asarray(segs).reshape(-1, 3)
    if len(segs):
        ax.hlines(segs[:, 0], segs[:, 1] - 0.5, segs[:, 1] + segs[:, 2] - 0.5, colors=[colour], linewidths=lw,
                  alpha=alpha)


def plot_rounds(path, specimen_z_m, segments, round_of_target, records, estimates, adaptive_image_m,
                fixed_image_m=None, fixed_segments=None, scores=None, title=None, overwrite=False, dpi=110,
                colours=None):
    """Draw the rounds of an adaptive scan (module docstring) and save the figure atomically.

    Parameters
    ----------
    path : str
        Output image (PNG by its extension).
    specimen_z_m : ndarray (rows, cols)
    segments : ndarray (n, 3)
        The adaptive μ-paths ``(row, col_start, length)`` in visit order.
    round_of_target : ndarray (n,)
        Round of each (from 0).
    records : list of dict
        Per round: ``a_priori``, ``data_rounds``, ``n_targets`` (as
        :func:`afmscan.sim.adaptive_scan.simulate_adaptive_scan` gives them).
    estimates : list of (ndarray or None)
        Per round, the estimate that chose it (None for the a-priori rounds).
    adaptive_image_m, fixed_image_m : ndarray
        The final reconstructions (adaptive; fixed μ-paths, optional).
    fixed_segments : ndarray (m, 3), optional
        The fixed plan's μ-paths.
    scores : dict, optional
        ``{"adaptive": (psnr_db, ssim, time_s), "fixed": (...)}`` for the titles.
    title : str, optional
    overwrite : bool
    dpi : float
        Resolution of the PNG.
    colours : int, optional
        Quantise the PNG to a fixed palette of this many colours (42-256: the round colours, greys
        and viridis): a smaller file, for figures kept in the repository (docs/).

    Returns
    -------
    str
        ``path``.
    """
    plt = pyplot()

    z = np.asarray(specimen_z_m, float) * 1e9
    lo, hi = (float(v) for v in np.percentile(z, [0.5, 99.5]))     # a few spikes do not squeeze the scale
    if hi <= lo:
        lo, hi = float(z.min()), float(z.max()) + 1e-9
    segs = np.asarray(segments).reshape(-1, 3)
    rk = np.asarray(round_of_target, int)
    chosen = [k for k, rd in enumerate(records) if not rd["a_priori"] and estimates[k] is not None]
    n_panels = 1 + len(chosen) + (1 if fixed_segments is not None else 0) + 1 + (1 if fixed_image_m is not None else 0)
    cols = 4 if n_panels > 6 else 3
    rows = -(-n_panels // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols + 0.8, 3.9 * rows + 0.6), squeeze=False,
                             layout="constrained")
    axes = list(axes.ravel())
    kw = dict(cmap="viridis", vmin=lo, vmax=hi, interpolation="nearest")
    scores = scores or {}

    def show(ax, img, text):
        im = ax.imshow(img, **kw)
        ax.set_title(text, fontsize=8.5)
        ax.set_xticks([])
        ax.set_yticks([])
        return im

    def rounds_text(rd):
        return "round 1" if rd["data_rounds"] == 1 else f"rounds 1–{rd['data_rounds']}"

    ax = axes.pop(0)
    im = show(ax, z, "specimen and the μ-paths of every round")
    handles = []
    for k, rd in enumerate(records):
        _paths(ax, segs[rk == k], _colour(k), lw=0.7)
        src = "a priori, spread out" if rd["a_priori"] else f"chosen from {rounds_text(rd)}"
        handles.append(plt.Line2D([], [], color=_colour(k), lw=3, label=f"round {k + 1}: {rd['n_targets']} μ-paths, {src}"))
    for k in chosen:
        ax = axes.pop(0)
        rd = records[k]
        show(ax, np.asarray(estimates[k], float) * 1e9,
             f"round {k + 1} (colour) on the estimate\nfrom {rounds_text(rd)}, {rd['n_samples_used']} samples")
        _paths(ax, segs[rk < k], (1, 1, 1), lw=0.35, alpha=0.45)
        _paths(ax, segs[rk == k], _colour(k), lw=1.0)
    if fixed_segments is not None:
        ax = axes.pop(0)
        show(ax, z, f"fixed μ-path plan, same budget\n({len(np.asarray(fixed_segments).reshape(-1, 3))} μ-paths at random)")
        _paths(ax, fixed_segments, (1, 1, 1), lw=0.6)

    def label(key, name):
        if key not in scores:
            return name
        p, s, t = scores[key]
        return f"{name}\nPSNR {p:.2f} dB, SSIM {s:.3f}, {t:.1f} s"

    if fixed_image_m is not None:
        show(axes.pop(0), np.asarray(fixed_image_m, float) * 1e9, label("fixed", "fixed μ-paths: reconstruction"))
    show(axes.pop(0), np.asarray(adaptive_image_m, float) * 1e9, label("adaptive", "adaptive: reconstruction"))
    for ax in axes:
        ax.axis("off")
    used = [a for a in fig.axes if a.get_visible() and a.axison]
    fig.colorbar(im, ax=used, shrink=0.5, label="height [nm]", pad=0.01)
    fig.legend(handles=handles, loc="outside lower center", ncols=min(3, len(handles)), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    if colours is None:
        return save_figure(fig, path, dpi=dpi, overwrite=overwrite)
    return _save_quantised(fig, path, dpi, int(colours), overwrite)


def _save_quantised(fig, path, dpi, colours, overwrite):
    """Save ``fig`` as a palette PNG of ``colours`` colours, atomically. The palette is fixed, not
    fitted: the round colours, 16 greys (text, anti-aliasing) and the rest spread along viridis
    (a fitted median-cut palette merges the thin round lines into the image's colours)."""
    plt = pyplot()
    n_fixed = len(ROUND_COLOURS) + 16
    if not n_fixed + 16 <= colours <= 256:
        raise InputError(f"colours must be between {n_fixed + 16} and 256, got {colours}")
    greys = np.repeat(np.linspace(0, 255, 16)[:, None], 3, 1)
    ramp = plt.get_cmap("viridis")(np.linspace(0, 1, colours - n_fixed))[:, :3] * 255
    pal = np.vstack([np.asarray(ROUND_COLOURS, float)[:, :3], greys, ramp]).round().astype(np.uint8)
    pal_img = Image.new("P", (1, 1))
    pal_img.putpalette(pal.ravel().tolist() + [0] * (3 * (256 - len(pal))))
    buf = io.BytesIO()
    try:
        fig.savefig(buf, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    buf.seek(0)
    out = io.BytesIO()
    Image.open(buf).convert("RGB").quantize(palette=pal_img, dither=Image.Dither.NONE).save(out, format="PNG",
                                                                                          optimize=True)
    write_bytes(path, out.getvalue(), overwrite=overwrite)
    return path
