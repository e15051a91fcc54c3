"""The figure of one imaging run: specimen, reconstruction, equal-time raster and |error| on one scale."""

from __future__ import annotations

import math

import numpy as np

from ._lazy import anchored_size_bar, pyplot
from .save import save_figure

__all__ = ["plot_run_comparison", "run_comparison_figure"]


def plot_run_comparison(path, specimen_m, reconstruction_m, size_m, raster_m=None, titles=None, overwrite=False,
                        dpi=110, uncertainty_m=None):
    """Save the comparison a microscopist shows: the specimen, the reconstruction, the raster of the
    same time and the reconstruction's error, side by side.

    Heights are in nm on one colour scale (the specimen's 0.5-99.5 percentiles; each image's own
    mean removed, as the scores are computed), ``|reconstruction - specimen|`` on the same span
    from 0 (the same nm per colour step), the posterior std (where there is one) on a scale of
    its own; axes in µm with the true aspect of the scan (non-square pixels are drawn as they
    are), a scale bar on the specimen.

    Parameters
    ----------
    path : str
        The PNG to write (atomically; an existing file only with ``overwrite``).
    specimen_m, reconstruction_m : ndarray
        Heights, metres, on the same grid.
    size_m : (float, float)
        Physical (width, height) of the scan, metres.
    raster_m : ndarray, optional
        The equal-time raster on the same grid (left out when None).
    titles : dict, optional
        Panel titles by key ``specimen``, ``reconstruction``, ``raster``, ``error``,
        ``uncertainty`` (e.g. with PSNR and SSIM and what they are scored against).
    uncertainty_m : ndarray, optional
        The reconstruction's per-pixel posterior std, metres (a last panel when given).

    Returns
    -------
    str
        The path written.

    Examples
    --------
    >>> import os, tempfile
    >>> z = np.outer(np.sin(np.linspace(0, 6, 32)), np.ones(40)) * 1e-8
    >>> p = plot_run_comparison(os.path.join(tempfile.mkdtemp(), "c.png"), z, z + 1e-10, (4e-6, 3.2e-6))
    >>> os.path.getsize(p) > 0
    True
    """
    fig = run_comparison_figure(specimen_m, reconstruction_m, size_m, raster_m, titles, uncertainty_m)
    return save_figure(fig, path, dpi=dpi, overwrite=overwrite)


def _scale_bar(ax, width_m):
    """A black bar of a round length (about a fifth of the width) and its label on a white box, lower right."""
    AnchoredSizeBar = anchored_size_bar()
    target = width_m / 5
    p = 10.0 ** math.floor(math.log10(target))
    length_m = max(m * p for m in (1, 2, 5) if m * p <= target)
    text = f"{length_m * 1e6:g} µm" if length_m >= 1e-6 else f"{length_m * 1e9:g} nm"
    bar = AnchoredSizeBar(ax.transData, length_m * 1e6, text, "lower right", pad=0.3, color="black", frameon=True,
                          size_vertical=width_m * 1e6 / 80, fontproperties={"size": 7})
    bar.patch.set(facecolor="white", alpha=0.85, edgecolor="black", linewidth=0.5)   # legible on any data
    ax.add_artist(bar)


def run_comparison_figure(specimen_m, reconstruction_m, size_m, raster_m=None, titles=None, uncertainty_m=None):
    """The figure :func:`plot_run_comparison` saves (a matplotlib ``Figure``, Agg).

    Each image is drawn over its physical extent, x and y in µm with equal scales, so a panel's
    width over height is ``size_m[0] / size_m[1]`` whatever the pixel shape.

    Examples
    --------
    >>> z = np.zeros((32, 64))
    >>> fig = run_comparison_figure(z, z, (1e-6, 1e-6))
    >>> fig.canvas.draw()
    >>> b = fig.axes[0].get_window_extent()
    >>> round(float(b.width / b.height), 2)      # 32 x 64 px over 1 x 1 µm: square
    1.0
    >>> import matplotlib.pyplot as plt; plt.close(fig)
    """
    plt = pyplot()

    titles = titles or {}
    z0 = np.asarray(specimen_m, float)
    centred = lambda a: (np.asarray(a, float) - np.mean(a)) * 1e9       # noqa: E731 (nm, mean removed)
    panels = [("specimen", centred(z0)), ("reconstruction", centred(reconstruction_m))]
    if raster_m is not None:
        panels.append(("raster", centred(raster_m)))
    lo, hi = np.percentile(panels[0][1], [0.5, 99.5])
    if not hi > lo:
        hi = lo + 1e-3
    # |error| on the heights' span from 0: one nm per colour step in every height panel
    panels.append(("error", np.abs(centred(reconstruction_m) - centred(z0))))
    if uncertainty_m is not None:
        panels.append(("uncertainty", np.asarray(uncertainty_m, float) * 1e9))
    ext = [0, size_m[0] * 1e6, size_m[1] * 1e6, 0]
    n = len(panels)
    aspect = size_m[1] / size_m[0]
    fig, axes = plt.subplots(1, n, figsize=(3.3 * n, 2.9 * aspect + 0.8), squeeze=False)
    default = {"error": "|reconstruction - specimen|", "uncertainty": "posterior std σ"}
    for ax, (key, img) in zip(axes[0], panels):
        if key == "uncertainty":
            top = float(np.max(img)) or 1e-3
            im = ax.imshow(img, cmap="inferno", vmin=0.0, vmax=top, extent=ext, interpolation="nearest")
            label = "σ (nm), own scale"
        elif key == "error":
            im = ax.imshow(img, cmap="viridis", vmin=0.0, vmax=hi - lo, extent=ext, interpolation="nearest")
            label = "|error| (nm)"
        else:
            im = ax.imshow(img, cmap="viridis", vmin=lo, vmax=hi, extent=ext, interpolation="nearest")
            label = "height (nm)"
        ax.set_title(titles.get(key, default.get(key, key)), fontsize=8)
        ax.set_xlabel("x (µm)", fontsize=7)
        cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
        cb.set_label(label, fontsize=7)
        cb.ax.tick_params(labelsize=6)
    _scale_bar(axes[0][0], size_m[0])
    axes[0][0].set_ylabel("y (µm)", fontsize=7)
    for ax in axes[0]:
        ax.tick_params(labelsize=6)
    fig.tight_layout()
    return fig
