"""Segmentation of granular material from background in side views (renders or photographs).

Pure NumPy / OpenCV. :func:`foreground_mask` contrasts each pixel against a background model: a
colour estimated from the image border (or given, or read from the metadata key ``background_bgr``),
refined as a low-order 2D polynomial per channel fitted over the pixels classified as background, so
that a smooth lighting gradient is absorbed. :func:`segment_material` keeps the granular material:
background is what is connected to the top edge; holes are filled; specks and particles flying
above the bed are dropped. Used by :mod:`analysis.profile` and :mod:`analysis.heap`.
"""
from __future__ import annotations

import numpy as np


class ProfileError(ValueError):
    """Bad input for an image analysis (unreadable image, no material, no scale)."""


def _cv2():
    import cv2  # local import so that importing analysis stays cheap
    return cv2


def _as_bgr_float(image) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ProfileError(f"expected an (H, W, 3) BGR or (H, W) grey image, got shape {img.shape}")
    return img[:, :, :3].astype(np.float32)


# ----------------------------------------------------------------------------------------------
# background model
# ----------------------------------------------------------------------------------------------

def estimate_background_color(image, border: str = "top", band: float = 0.04) -> np.ndarray:
    """Median BGR colour of a band along the image border.

    ``border="top"`` uses the top rows (side view of a bed: the top is empty), ``"all"`` the
    four borders (rods on a background). ``band`` is the band width as a fraction of the
    image height (at least 2 pixels).
    """
    img = _as_bgr_float(image)
    h, w = img.shape[:2]
    b = max(2, int(round(band * min(h, w))))
    parts = [img[:b].reshape(-1, 3)]
    if border == "all":
        parts += [img[-b:].reshape(-1, 3), img[:, :b].reshape(-1, 3), img[:, -b:].reshape(-1, 3)]
    elif border != "top":
        raise ValueError("border must be 'top' or 'all'")
    return np.median(np.concatenate(parts), axis=0)


def _poly_terms(xn, yn, degree):
    terms = []
    for i in range(degree + 1):
        for j in range(degree + 1 - i):
            terms.append(xn ** i * yn ** j)
    return terms


def fit_background_model(image, bg_pixels: np.ndarray, degree: int = 2, max_samples: int = 20000,
                         seed: int = 0) -> np.ndarray:
    """Background image (H, W, 3) float: per channel a 2D polynomial of ``degree`` in the pixel
    coordinates, least-squares fitted over the pixels where ``bg_pixels`` is True.

    Falls back to the median colour when there are too few background pixels for the fit.
    """
    img = _as_bgr_float(image)
    h, w = img.shape[:2]
    vs, us = np.nonzero(bg_pixels)
    nterms = (degree + 1) * (degree + 2) // 2
    if len(us) < 10 * nterms:
        col = np.median(img[bg_pixels], axis=0) if len(us) else estimate_background_color(img)
        return np.broadcast_to(col.astype(np.float32), img.shape).copy()
    if len(us) > max_samples:
        pick = np.random.default_rng(seed).choice(len(us), max_samples, replace=False)
        us, vs = us[pick], vs[pick]
    sx, sy = 2.0 / max(w - 1, 1), 2.0 / max(h - 1, 1)
    a = np.stack(_poly_terms(us * sx - 1.0, vs * sy - 1.0, degree), axis=1)
    coef, *_ = np.linalg.lstsq(a, img[vs, us].astype(np.float64), rcond=None)
    xp = (np.arange(w) * sx - 1.0)[:, None] ** np.arange(degree + 1)[None, :]  # (W, d+1)
    yp = (np.arange(h) * sy - 1.0)[:, None] ** np.arange(degree + 1)[None, :]  # (H, d+1)
    model = np.empty((h, w, 3), np.float32)
    for ch in range(3):
        cm = np.zeros((degree + 1, degree + 1))  # cm[j, i]: coefficient of x^i y^j
        t = 0
        for i in range(degree + 1):
            for j in range(degree + 1 - i):
                cm[j, i] = coef[t, ch]
                t += 1
        model[:, :, ch] = yp @ cm @ xp.T
    return model


SHADOW_BRIGHTNESS = (0.3, 1.6)  # brightness ratios to the background model read as its shadow / light


def _contrast(img: np.ndarray, model: np.ndarray, smooth: float, shadows: bool = False) -> np.ndarray:
    """Distance of each pixel's colour to the background model (grey levels).

    With ``shadows`` the background is allowed to be darker or lighter by a factor in
    ``SHADOW_BRIGHTNESS`` without its chromaticity changing (a shadow cast on a wall, a light
    gradient): the distance is the colour's chromatic distortion |I - a B| (a = <I, B> / |B|^2,
    Horprasert et al. 1999) plus |B| times how far a lies outside that range."""
    cv2 = _cv2()
    if smooth > 0:
        img = cv2.GaussianBlur(img, (0, 0), smooth)
    if not shadows:
        diff = img - model
        return np.sqrt((diff * diff).sum(axis=2))
    bb = np.maximum((model * model).sum(axis=2), 1.0)
    a = (img * model).sum(axis=2) / bb
    cd = img - a[:, :, None] * model
    lo, hi = SHADOW_BRIGHTNESS
    out = np.maximum(np.maximum(lo - a, a - hi), 0.0) * np.sqrt(bb)
    return np.sqrt((cd * cd).sum(axis=2) + out * out)


def _nearer_material(img: np.ndarray, model: np.ndarray, material, smooth: float) -> np.ndarray:
    """Pixels nearer (in colour) to one of the ``material`` colours than to the background model."""
    cv2 = _cv2()
    if smooth > 0:
        img = cv2.GaussianBlur(img, (0, 0), smooth)
    d_bg = ((img - model) ** 2).sum(axis=2)
    mats = np.asarray(material, np.float32).reshape(-1, 3)
    d_mat = np.min([((img - m) ** 2).sum(axis=2) for m in mats], axis=0)
    return d_mat < d_bg


def _threshold(contrast: np.ndarray, bg_pixels: np.ndarray, min_contrast: float, k_sigma: float) -> float:
    """Noise-based threshold: median + k_sigma robust sigmas of the contrast over the pixels
    believed to be background (at least ``min_contrast``). Not Otsu: with several material
    colours Otsu can split between material layers and lose the low-contrast ones."""
    vals = contrast[bg_pixels] if bg_pixels is not None and bg_pixels.sum() > 50 else contrast[: 2]
    med = float(np.median(vals))
    mad = float(np.median(np.abs(vals - med))) * 1.4826
    return max(med + k_sigma * mad, min_contrast)


def _top_connected_background(fg: np.ndarray) -> np.ndarray:
    """Pixels of ``~fg`` connected (4-neighbourhood) to the top row."""
    cv2 = _cv2()
    n, lab = cv2.connectedComponents((~fg).astype(np.uint8), connectivity=4)
    top_labels = np.unique(lab[0][~fg[0]])
    return np.isin(lab, top_labels[top_labels > 0]) if len(top_labels) else np.zeros_like(fg)


def _flood_background(img: np.ndarray, border: str, tol: float) -> np.ndarray:
    """Region grown from the top row (or all borders) over the smoothed image, comparing each
    pixel with its neighbour (floating range ``tol`` grey levels per channel): follows smooth
    lighting gradients, stops at the edges of the material."""
    cv2 = _cv2()
    h, w = img.shape[:2]
    sm = cv2.GaussianBlur(img, (0, 0), 2.0)
    mask = np.zeros((h + 2, w + 2), np.uint8)
    seeds = [(u, 0) for u in range(0, w, 4)]
    if border == "all":
        seeds += [(u, h - 1) for u in range(0, w, 4)] + [(0, v) for v in range(0, h, 4)] + \
                 [(w - 1, v) for v in range(0, h, 4)]
    ref = estimate_background_color(img, border=border)
    flags = 4 | cv2.FLOODFILL_MASK_ONLY | (255 << 8)
    for (u, v) in seeds:
        if mask[v + 1, u + 1]:
            continue
        if np.abs(sm[v, u] - ref).max() > 60:  # a seed on material (or far off the border colour)
            continue
        cv2.floodFill(sm, mask, (u, v), (0, 0, 0), (tol,) * 3, (tol,) * 3, flags)
    return mask[1:-1, 1:-1].astype(bool)


def foreground_mask(image, background=None, border: str = "top", degree: int = 2, iterations: int = 3,
                    smooth: float = 1.0, min_contrast: float = 12.0, k_sigma: float = 8.0, flood_tol: float = 3.0,
                    fill_from_top: bool = True, shadows: bool = False, material=None, return_info: bool = False):
    """Pixels that differ from the (smoothly varying) background: bool (H, W).

    ``background``: a BGR triple (starting colour of the model), or None to estimate it from
    the ``border`` band. The model is then refined ``iterations`` times as a polynomial of
    ``degree`` (1 in the first pass) fitted over the background pixels -- those connected to the
    top edge when ``fill_from_top``, else all non-foreground pixels -- eroded away from the
    edges. ``shadows``: a background darkened or lightened without changing colour stays
    background (see :func:`_contrast`; for photographs, not for our renders, whose grey or dark
    particles it could take for shadow). ``material``: one or more BGR colours of the material;
    then a pixel is material when its colour is nearer to one of them than to the background
    model (for images where the contrast threshold cannot decide). With ``return_info`` also returns a dict with ``contrast`` (float map, distance to
    the background model), ``model`` (the background image), ``threshold``.
    """
    cv2 = _cv2()
    img = _as_bgr_float(image)
    h, w = img.shape[:2]
    if background is None:
        col = estimate_background_color(img, border=border)
    else:
        col = np.asarray(background, dtype=np.float32).reshape(3)
    model = np.broadcast_to(col.astype(np.float32), img.shape).copy()
    kernel = np.ones((5, 5), np.uint8)
    bg_guess = _flood_background(img, border, flood_tol)
    if bg_guess.sum() >= 50:  # first model from the flood-filled region: follows strong gradients
        bg_guess = cv2.erode(bg_guess.astype(np.uint8), kernel).astype(bool)
        if bg_guess.sum() >= 50:
            model = fit_background_model(img, bg_guess, degree=degree)
    if bg_guess.sum() < 50:
        bg_guess = np.zeros((h, w), bool)
        band = max(2, int(round(0.04 * min(h, w))))
        bg_guess[:band] = True
        if border == "all":
            bg_guess[-band:] = bg_guess[:, :band] = bg_guess[:, -band:] = True
    fg = None
    for it in range(iterations + 1):
        contrast = _contrast(img, model, smooth, shadows)
        thr = _threshold(contrast, bg_guess, min_contrast, k_sigma)
        fg = contrast > thr if material is None else _nearer_material(img, model, material, smooth)
        if it == iterations:
            break
        bg = _top_connected_background(fg) if fill_from_top else ~fg
        bg = cv2.erode(bg.astype(np.uint8), kernel).astype(bool)
        if bg.sum() < 50:
            break
        bg_guess = bg
        model = fit_background_model(img, bg, degree=degree)
    if return_info:
        return fg, {"contrast": contrast, "model": model, "threshold": float(thr),
                    "background_bgr": [float(c) for c in np.median(model[: max(2, h // 25)].reshape(-1, 3), 0)]}
    return fg


def segment_material(image, background=None, keep: str = "bottom", min_area_frac: float = 2e-4,
                     open_px: int = 1, return_info: bool = False, **kwargs):
    """Bool mask (H, W) of the granular material seen from the side.

    Robust to lighting gradients (polynomial background model), noise, blur, JPEG artefacts
    and particles in several colours: background is what is connected to the top edge,
    everything enclosed by material is material. ``keep``: "bottom" keeps the material
    components touching the bottom edge (the bed; falls back to the largest component),
    "largest" the largest, "all" every component of at least ``min_area_frac`` of the image.
    ``background``: BGR colour (e.g. the metadata ``background_bgr``) or None to estimate.
    Extra keyword arguments go to :func:`foreground_mask`. With ``return_info`` returns
    ``(mask, info)`` (see :func:`foreground_mask`).
    """
    cv2 = _cv2()
    fg, info = foreground_mask(image, background=background, return_info=True, **kwargs)
    if open_px > 0:
        k = np.ones((2 * open_px + 1, 2 * open_px + 1), np.uint8)
        fg = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_OPEN, k).astype(bool)
    mat = ~_top_connected_background(fg)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mat.astype(np.uint8), connectivity=8)
    h, w = mat.shape
    min_area = max(4, int(min_area_frac * h * w))
    areas = stats[1:, cv2.CC_STAT_AREA]
    ok = np.nonzero(areas >= min_area)[0] + 1
    if keep == "bottom":
        bottom = np.unique(lab[-1][mat[-1]])
        sel = np.intersect1d(ok, bottom)
        if len(sel) == 0 and len(ok):
            sel = ok[[np.argmax(stats[ok, cv2.CC_STAT_AREA])]]
    elif keep == "largest":
        sel = ok[[np.argmax(stats[ok, cv2.CC_STAT_AREA])]] if len(ok) else ok
    elif keep == "all":
        sel = ok
    else:
        raise ValueError("keep must be 'bottom', 'largest' or 'all'")
    mask = np.isin(lab, sel) if len(sel) else np.zeros_like(mat)
    if return_info:
        info["raw_foreground"] = fg
        return mask, info
    return mask


# ----------------------------------------------------------------------------------------------
# profile
# ----------------------------------------------------------------------------------------------
