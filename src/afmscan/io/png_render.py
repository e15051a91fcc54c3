"""A height map drawn as a picture (colour map, colour bar in nm, scale bar, title) with Pillow.

Written here rather than as a matplotlib figure: the picture needs no axes, and matplotlib's
import and figure layout cost about a second per ``afmscan image`` run, where this takes a few
tens of milliseconds. The colour maps are computed in numpy: ``afmhot`` (Gwyddion-like, the
default: ``r = 2x``, ``g = 2x - 1/2``, ``b = 2x - 1``, clipped) and ``gray`` exactly; any other
name is looked up in matplotlib's colour maps (imported only then).
"""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw, ImageFont
import importlib.util
import os

__all__ = ["render_height_map", "colormap_rgb"]

_BOX_PX = 440          # the image is drawn to fit this square
_BAR_W = 18            # colour bar width
_MARGIN = 14


def colormap_rgb(t, cmap="afmhot"):
    """RGB bytes (..., 3) of the colour map ``cmap`` at ``t`` in [0, 1] (NaN -> white)."""
    t = np.asarray(t, float)
    nan = ~np.isfinite(t)
    x = np.clip(np.where(nan, 0.0, t), 0.0, 1.0)
    if cmap == "afmhot":
        rgb = np.stack([np.clip(2 * x, 0, 1), np.clip(2 * x - 0.5, 0, 1), np.clip(2 * x - 1, 0, 1)], axis=-1)
    elif cmap == "gray":
        rgb = np.stack([x, x, x], axis=-1)
    else:
        from matplotlib import colormaps  # matplotlib: only for a colour map Pillow's drawing lacks

        rgb = colormaps[cmap](x)[..., :3]
    out = np.round(rgb * 255).astype(np.uint8)
    out[nan] = 255
    return out


def _nice_length(width_m):
    """A round length of about a fifth of the width, and its label."""
    target = width_m / 5
    p = 10.0 ** math.floor(math.log10(target))
    length = max(m * p for m in (1, 2, 5) if m * p <= target) if target >= p else p
    for unit, f in (("mm", 1e-3), ("µm", 1e-6), ("nm", 1e-9), ("pm", 1e-12)):
        if length >= f * 0.999:
            v = length / f
            return length, f"{v:g} {unit}"
    return length, f"{length:g} m"


def _ticks(lo, hi, n=5):
    """Round tick values inside [lo, hi]."""
    if not hi > lo:
        return [lo]
    step = (hi - lo) / n
    p = 10.0 ** math.floor(math.log10(step))
    step = min(m * p for m in (1, 2, 2.5, 5, 10) if m * p >= step)
    first = math.ceil(lo / step) * step
    return [first + k * step for k in range(int((hi - first) / step + 1e-9) + 1)]


def _dejavu():
    """Matplotlib's DejaVu Sans (it has µ), found without importing matplotlib; or None."""
    spec = importlib.util.find_spec("matplotlib")
    for root in (spec.submodule_search_locations or []) if spec else []:
        path = os.path.join(root, "mpl-data", "fonts", "ttf", "DejaVuSans.ttf")
        if os.path.isfile(path):
            return path
    return None


def _font(size):
    """A font for the labels, and whether it draws µ (else the labels say ``um``)."""
    path = _dejavu()
    if path:
        try:
            return ImageFont.truetype(path, size), True
        except OSError:
            pass
    try:
        return ImageFont.load_default(size=size), False
    except TypeError:                     # Pillow < 10.1: the bitmap font only
        return ImageFont.load_default(), False


def render_height_map(z_m, pixel_size_m=None, title=None, cmap="afmhot", zlabel="height (nm)", zero_based=False):
    """The picture of a height map, as a Pillow RGB image.

    Parameters
    ----------
    z_m : ndarray (rows, cols)
        Heights in metres (NaN drawn white).
    pixel_size_m : float or (float, float), optional
        ``(dy, dx)``: with it a scale bar is drawn and the pixel aspect respected.
    title : str, optional
    cmap : str
    zlabel : str
        The colour bar's label (the values are drawn in nm).
    zero_based : bool
        Start the colour scale at 0 instead of the minimum (a std, an error magnitude).

    Returns
    -------
    PIL.Image.Image
    """
    z = np.asarray(z_m, float)
    h, w = z.shape
    zn = z * 1e9
    finite = np.isfinite(zn)
    lo = 0.0 if zero_based else (float(np.min(zn[finite])) if finite.any() else 0.0)
    hi = float(np.max(zn[finite])) if finite.any() else 1.0
    span = hi - lo if hi > lo else 1.0
    rgb = colormap_rgb((zn - lo) / span, cmap)
    aspect = 1.0
    if pixel_size_m is not None:
        dy, dx = (pixel_size_m, pixel_size_m) if np.ndim(pixel_size_m) == 0 else pixel_size_m
        aspect = float(dy) / float(dx)
    scale = _BOX_PX / max(w, h * aspect)
    W, H = max(1, int(round(w * scale))), max(1, int(round(h * aspect * scale)))
    img = Image.fromarray(rgb, "RGB")
    img = img.resize((W, H), Image.NEAREST if scale >= 1 else Image.BOX)

    (f_title, _), (f_text, has_mu) = _font(15), _font(12)
    top = _MARGIN + (24 if title else 0)
    bar_x = _MARGIN + W + 14
    canvas_w = bar_x + _BAR_W + 64
    canvas_h = top + H + _MARGIN + 6
    out = Image.new("RGB", (canvas_w, canvas_h), "white")
    out.paste(img, (_MARGIN, top))
    d = ImageDraw.Draw(out)
    d.rectangle([_MARGIN - 1, top - 1, _MARGIN + W, top + H], outline=(0, 0, 0))
    if title:
        d.text((_MARGIN, _MARGIN - 2), str(title), fill=(0, 0, 0), font=f_title)

    # the colour bar: bottom = lo, top = hi, ticks in nm
    ramp = colormap_rgb(np.linspace(1.0, 0.0, H)[:, None].repeat(_BAR_W, axis=1), cmap)
    out.paste(Image.fromarray(ramp, "RGB"), (bar_x, top))
    d.rectangle([bar_x - 1, top - 1, bar_x + _BAR_W, top + H], outline=(0, 0, 0))
    for v in _ticks(lo, hi):
        y = top + H - 1 - int(round((v - lo) / span * (H - 1)))
        d.line([bar_x + _BAR_W, y, bar_x + _BAR_W + 4, y], fill=(0, 0, 0))
        d.text((bar_x + _BAR_W + 6, y - 7), f"{v:g}", fill=(0, 0, 0), font=f_text)
    label = Image.new("RGB", (H, 16), "white")
    ImageDraw.Draw(label).text((max(0, H // 2 - 36), 0), str(zlabel), fill=(0, 0, 0), font=f_text)
    out.paste(label.rotate(90, expand=True), (canvas_w - 18, top))

    if pixel_size_m is not None:          # the scale bar, lower right, on a white box (legible on any data)
        length_m, text = _nice_length(w * float(dx))
        text = text if has_mu else text.replace("µ", "u")
        bar_px = max(1, int(round(length_m / float(dx) * scale)))
        thick = max(3, H // 100)
        x1, y1 = _MARGIN + W - 10, top + H - 8
        tw = d.textlength(text, font=f_text)
        box_w = max(bar_px, tw) + 10
        cx = x1 - bar_px / 2
        d.rectangle([cx - box_w / 2, y1 - thick - 20, cx + box_w / 2, y1 + 4], fill=(255, 255, 255),
                    outline=(0, 0, 0))
        d.rectangle([x1 - bar_px, y1 - thick, x1, y1], fill=(0, 0, 0))
        d.text((cx, y1 - thick - 3), text, fill=(0, 0, 0), font=f_text, anchor="md")
    else:
        d.text((_MARGIN, top + H + 2), f"{h} x {w} px", fill=(0, 0, 0), font=f_text)
    return out
