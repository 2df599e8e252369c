"""Optional annotations of a rendered image: a time stamp, a scale bar and a colour bar (the speed
colormap) or a legend (species and tag colours). NumPy and OpenCV.

They are drawn in strips the framing leaves free (:func:`reserve`: a band at the bottom for the time
stamp and the scale bar, a column at the right for the colour bar), so they never cover material,
and are recorded in the image metadata (:mod:`analysis.imagemeta`)::

    "annotations": {"scale_bar": {"length_m": L, "label": "5 mm", "px": [u0, v0, u1, v1]},
                    "time_stamp": {"time": t, "label": "t = 0.250 s", "px": [...]},
                    "color_bar": {"quantity": "speed", "unit": "m/s", "vmin": a, "vmax": b, "px": [...]}
                    | "legend": {"quantity": "species", "labels": [...], "px": [...]}},
    "annotations_px": [[u0, v0, u1, v1], ...]   # every box drawn in (inclusive pixel bounds)

The scale bar is ``round(L / metres_per_pixel)`` pixels long, L the largest 1, 2 or 5 x 10^k m not
above a fifth of the image's width. The colour bar runs from ``vmin`` (bottom row) to ``vmax`` (top
row) through the same colormap as the particles (:func:`taichi_dem.render.colors.colormap`).
"""
from __future__ import annotations

import math

import numpy as np

from .colors import colormap

INK_BGR = (20, 20, 20)   # text and the scale bar (the container's lines are 70, 70, 70)
_FONT = 0                # cv2.FONT_HERSHEY_SIMPLEX


def _cv2():
    import cv2

    return cv2


def reserve(width: int, height: int, time_stamp: bool = False, scale_bar: bool = False,
            color_bar: bool = False) -> tuple[int, int]:
    """Pixels (right, bottom) the framing leaves free for the annotations asked for (0, 0 for none)."""
    bottom = max(24, round(0.075 * height)) if (time_stamp or scale_bar) else 0
    right = max(56, round(0.11 * width)) if color_bar else 0
    return min(right, width // 3), min(bottom, height // 4)


def round_length(target_m: float) -> float:
    """The largest 1, 2 or 5 x 10^k metres not above ``target_m`` (> 0)."""
    k = math.floor(math.log10(target_m))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0 ** k <= target_m * (1 + 1e-9):
            return m * 10.0 ** k
    return 10.0 ** k


def length_label(length_m: float) -> str:
    """``0.005`` -> ``5 mm``; ``0.2`` -> ``20 cm``; ``2`` -> ``2 m``; ``5e-4`` -> ``500 um``."""
    for unit, f in (("m", 1.0), ("cm", 1e-2), ("mm", 1e-3), ("um", 1e-6)):
        if length_m >= f * (1 - 1e-9) and (unit != "cm" or length_m >= 0.1):
            return f"{length_m / f:.3g} {unit}"
    return f"{length_m:.3g} m"


def _font_scale(height: int) -> float:
    return max(0.35, 0.55 * height / 720)


def _text(image, text, org, scale, thickness=1):
    cv2 = _cv2()
    cv2.putText(image, text, (int(org[0]), int(org[1])), _FONT, scale, INK_BGR, thickness, cv2.LINE_AA)
    (tw, th), base = cv2.getTextSize(text, _FONT, scale, thickness)
    return [int(org[0]), int(org[1]) - th, int(org[0]) + tw, int(org[1]) + base]


def _union(boxes, shape):
    h, w = shape[:2]
    u0, v0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
    u1, v1 = max(b[2] for b in boxes), max(b[3] for b in boxes)
    return [max(0, u0), max(0, v0), min(w - 1, u1), min(h - 1, v1)]


def draw_scale_bar(image, meta: dict, bottom: int) -> dict:
    """A horizontal bar of a round length at the lower left, in the bottom band; returns its record."""
    h, w = image.shape[:2]
    s = meta["metres_per_pixel"]
    length = round_length(0.2 * w * s)
    n = max(1, int(round(length / s)))
    thick = max(2, round(h / 240))
    u0 = max(4, round(0.03 * w))
    v_mid = h - bottom // 2
    v0 = v_mid - thick // 2
    image[v0:v0 + thick, u0:u0 + n] = INK_BGR
    label = length_label(length)
    fs = _font_scale(h)
    box = _text(image, label, (u0 + n + round(0.6 * fs * 20), v_mid + round(7 * fs)), fs)
    return dict(length_m=float(length), label=label, px=[u0, v0, u0 + n - 1, v0 + thick - 1],
                box=_union([[u0, v0, u0 + n - 1, v0 + thick - 1], box], image.shape))


def draw_time_stamp(image, meta: dict, time: float, bottom: int, right: int) -> dict:
    """``t = 0.250 s`` at the lower right of the bottom band; returns its record."""
    cv2 = _cv2()
    h, w = image.shape[:2]
    label = f"t = {time:.3f} s" if abs(time) < 100 else f"t = {time:.1f} s"
    fs = _font_scale(h)
    (tw, _), _ = cv2.getTextSize(label, _FONT, fs, 1)
    box = _text(image, label, (w - right - tw - max(4, round(0.03 * w)), h - bottom // 2 + round(7 * fs)), fs)
    return dict(time=float(time), label=label, px=_union([box], image.shape))


def draw_color_bar(image, meta: dict, vmin: float, vmax: float, right: int, bottom: int,
                   quantity: str = "speed", unit: str = "m/s") -> dict:
    """A vertical colormap strip in the right column, vmin at its bottom row, vmax at its top row, both
    written beside it and the unit above it; returns its record (``px``: the strip only)."""
    h, w = image.shape[:2]
    fs = _font_scale(h)
    bw = max(8, round(0.018 * w))
    u0 = w - right + max(4, round(0.12 * right))
    v0, v1 = round(0.12 * h), h - bottom - round(0.08 * h)
    rows = np.arange(v0, v1 + 1)
    vals = vmax - (rows - v0) / max(v1 - v0, 1) * (vmax - vmin)
    image[v0:v1 + 1, u0:u0 + bw] = colormap(vals, vmin, vmax)[:, None, :]
    image[v0:v1 + 1, [u0 - 1, u0 + bw]] = INK_BGR
    image[[v0 - 1, v1 + 1], u0 - 1:u0 + bw + 1] = INK_BGR
    boxes = [[u0 - 1, v0 - 1, u0 + bw, v1 + 1]]
    tx, half = u0 + bw + 4, round(8 * fs)   # half: about half a digit's height
    boxes.append(_text(image, f"{vmax:.3g}", (tx, v0 + half), 0.85 * fs))
    boxes.append(_text(image, f"{vmin:.3g}", (tx, v1 + half), 0.85 * fs))
    title = f"{quantity} ({unit})" if unit else quantity
    (tw, _), _ = _cv2().getTextSize(title, _FONT, 0.85 * fs, 1)
    boxes.append(_text(image, title, (max(w - right, min(u0 - 1, w - tw - 3)), v0 - 3 * half), 0.85 * fs))
    return dict(quantity=quantity, unit=unit, vmin=float(vmin), vmax=float(vmax),
                px=[u0, v0, u0 + bw - 1, v1], box=_union(boxes, image.shape))


def draw_legend(image, meta: dict, labels, colors_bgr, right: int, quantity: str = "species") -> dict:
    """Swatches of the colours of ``labels`` (at most 10) in the right column; returns its record."""
    h, w = image.shape[:2]
    fs = _font_scale(h)
    sw = max(8, round(0.018 * w))
    u0 = w - right + max(4, round(0.12 * right))
    v = round(0.12 * h)
    boxes = [_text(image, quantity, (u0, v - round(24 * fs)), 0.85 * fs)]
    for lab, col in list(zip(labels, colors_bgr))[:10]:
        image[v:v + sw, u0:u0 + sw] = np.asarray(col, np.uint8)
        boxes.append([u0, v, u0 + sw - 1, v + sw - 1])
        boxes.append(_text(image, str(lab), (u0 + sw + 4, v + sw - 1), 0.85 * fs))
        v += sw + max(4, round(0.4 * sw))
    return dict(quantity=quantity, labels=[str(x) for x in labels][:10], box=_union(boxes, image.shape))


def annotate(image, meta: dict, reserved: tuple[int, int], time: float | None = None, scale_bar: bool = False,
             color_bar: dict | None = None):
    """Draw the annotations asked for into ``image`` (in place) and record them in ``meta``.

    reserved: (right, bottom) pixels :func:`reserve` left free (filled with the background first).
    time: the time stamp's simulated time (s), None for none. color_bar: None, or
    ``{"vmin", "vmax", "quantity", "unit"}`` for a colormap bar, or ``{"labels", "colors", "quantity"}``
    for a legend. Returns ``image``.
    """
    right, bottom = reserved
    h, w = image.shape[:2]
    bg = np.asarray(meta.get("background_bgr", (255, 255, 255)), np.uint8)
    if bottom:
        image[h - bottom:, :] = bg
    if right:
        image[:, w - right:] = bg
    notes = {}
    if scale_bar:
        notes["scale_bar"] = draw_scale_bar(image, meta, bottom)
    if time is not None:
        notes["time_stamp"] = draw_time_stamp(image, meta, time, bottom, right)
    if color_bar is not None:
        if "labels" in color_bar:
            notes["legend"] = draw_legend(image, meta, color_bar["labels"], color_bar["colors"], right,
                                          color_bar.get("quantity", "species"))
        else:
            notes["color_bar"] = draw_color_bar(image, meta, color_bar["vmin"], color_bar["vmax"], right, bottom,
                                                color_bar.get("quantity", "speed"), color_bar.get("unit", "m/s"))
    if notes:
        meta["annotations"] = notes
        meta["annotations_px"] = [n.pop("box", n.get("px")) for n in notes.values()]
    return image
