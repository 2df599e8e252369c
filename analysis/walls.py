"""Container lines drawn in an image, and regions of interest: what the analyses leave out.

Pure NumPy / OpenCV. taichi-dem's renderer draws the container's edges, rims and coil as thin
lines and lists them in the image metadata (:mod:`analysis.imagemeta`: ``walls_px``, segments
``[u0, v0, u1, v1]`` in pixel-centre coordinates, ``wall_thickness_px``, ``wall_bgr``).
:func:`wall_mask` rasterises them (widened by the blur margin), :func:`remove_walls` paints them
over from their surroundings (OpenCV's Telea inpainting), so that a segmentation sees neither a
box's top edge as the top of a bed nor a coil as particles. An image of our renderer written
before the metadata held the segments (or without its sidecar) still marks its lines by their
colour: long straight runs of exactly ``wall_bgr`` (:func:`wall_mask_by_colour`).
:func:`crop` cuts a region of interest and moves the metadata's origin with it.
"""
from __future__ import annotations

import numpy as np

LINE_BGR = (70, 70, 70)  # the renderer's default container line colour (taichi_dem.render.renderer)

__all__ = ["wall_mask", "wall_mask_by_colour", "clear_annotations", "remove_walls", "crop", "parse_roi"]


BG_TRACE = 12    # grey levels: an inpainted line pixel this close to the background is background


def _cv2():
    import cv2
    return cv2


def wall_mask(meta: dict | None, shape, margin_px: int = 1, flat_only: bool = False) -> np.ndarray:
    """Bool (H, W): the pixels within ``wall_thickness_px / 2 + margin_px`` of a drawn container
    segment of ``meta["walls_px"]`` (all False without such metadata). ``flat_only``: of the segments
    closer to horizontal than 45 degrees only (those a surface can run along and hide under)."""
    cv2 = _cv2()
    h, w = shape[:2]
    out = np.zeros((h, w), np.uint8)
    segs = (meta or {}).get("walls_px") or []
    if not segs:
        return out.astype(bool)
    t = int((meta or {}).get("wall_thickness_px", 1)) + 2 * int(margin_px)
    for u0, v0, u1, v1 in segs:
        if flat_only and abs(v1 - v0) > abs(u1 - u0):
            continue
        p0 = (int(round(u0 * 16)), int(round(v0 * 16)))
        p1 = (int(round(u1 * 16)), int(round(v1 * 16)))
        cv2.line(out, p0, p1, 1, max(1, t), cv2.LINE_8, shift=4)
    return out.astype(bool)


def wall_mask_by_colour(image, colour=LINE_BGR, min_run: int = 25, tol: float = 2.5) -> np.ndarray:
    """Bool (H, W): pixels of exactly ``colour`` (within ``tol`` per channel) on a horizontal or
    vertical run of at least ``min_run`` pixels of that colour, widened by one pixel."""
    cv2 = _cv2()
    img = np.asarray(image)[:, :, :3].astype(np.int16)
    same = (np.abs(img - np.asarray(colour, np.int16)).max(axis=2) <= tol).astype(np.uint8)
    runs = cv2.morphologyEx(same, cv2.MORPH_OPEN, np.ones((1, min_run), np.uint8)) | \
        cv2.morphologyEx(same, cv2.MORPH_OPEN, np.ones((min_run, 1), np.uint8))
    return cv2.dilate(runs, np.ones((3, 3), np.uint8)).astype(bool)


def clear_annotations(img, meta: dict | None):
    """``img`` (in place) with the boxes of the renderer's annotations (``annotations_px``: time stamp,
    scale bar, colour bar) painted in the background colour: no analysis takes them for material."""
    bg = np.asarray((meta or {}).get("background_bgr", (255, 255, 255)), np.uint8)
    h, w = img.shape[:2]
    for u0, v0, u1, v1 in (meta or {}).get("annotations_px") or []:
        img[max(0, int(v0)):min(h, int(v1) + 1), max(0, int(u0)):min(w, int(u1) + 1)] = bg
    return img


def remove_walls(image, meta: dict | None):
    """(image without the container's lines, their mask). The lines come from the metadata's
    ``walls_px``; an image of taichi-dem's renderer without them (``format`` set, no segments)
    is searched for straight runs of its line colour. Other images come back unchanged. The
    renderer's annotations (:func:`clear_annotations`) go first."""
    cv2 = _cv2()
    img = clear_annotations(np.array(np.asarray(image)[:, :, :3], dtype=np.uint8), meta)
    if meta and meta.get("walls_px"):
        mask = wall_mask(meta, img.shape)
    elif meta and str(meta.get("format", "")).startswith("taichi-dem-image"):
        mask = wall_mask_by_colour(img, meta.get("wall_bgr", LINE_BGR))
    else:
        return img, np.zeros(img.shape[:2], bool)
    if not mask.any():
        return img, mask
    out = cv2.inpaint(img, mask.astype(np.uint8), 3, cv2.INPAINT_TELEA)
    # where the line ran over background the inpainting leaves a faint trace (254 for 255): a
    # segmentation with a tight background tolerance would take it for material, and close the gap
    # from it to a heap beside the wall. Such pixels get the background colour exactly.
    bg = np.asarray((meta or {}).get("background_bgr", img[0, 0]), np.int16)
    faint = mask & (np.abs(out.astype(np.int16) - bg).max(axis=2) <= BG_TRACE)
    out[faint] = bg.astype(np.uint8)
    return out, mask


def parse_roi(text: str, width: int, height: int):
    """``"x0,y0,x1,y1"`` pixels (x right, y down; x1, y1 exclusive) -> a tuple of ints inside the
    image; ``ValueError`` with one line when it is not."""
    try:
        vals = [int(round(float(t))) for t in str(text).split(",")]
    except ValueError:
        raise ValueError(f"--roi expects x0,y0,x1,y1 in pixels, got {text!r}") from None
    if len(vals) != 4:
        raise ValueError(f"--roi expects four numbers x0,y0,x1,y1, got {text!r}")
    x0, y0, x1, y1 = vals
    if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
        raise ValueError(f"--roi {text} must satisfy 0 <= x0 < x1 <= {width} and 0 <= y0 < y1 <= {height}")
    if x1 - x0 < 16 or y1 - y0 < 16:
        raise ValueError(f"--roi {text} is smaller than 16 x 16 pixels")
    return x0, y0, x1, y1


def crop(image, meta: dict | None, roi):
    """(image[y0:y1, x0:x1], metadata with its origin moved to the crop and its wall segments
    shifted); ``meta`` None stays None."""
    x0, y0, x1, y1 = roi
    out = np.asarray(image)[y0:y1, x0:x1]
    if meta is None:
        return out, None
    m = dict(meta, width=x1 - x0, height=y1 - y0)
    if "metres_per_pixel" in m:
        s = float(m["metres_per_pixel"])
        m["left_m"] = float(m.get("left_m", 0.0)) + x0 * s
        m["top_m"] = float(m.get("top_m", np.asarray(image).shape[0] * s)) - y0 * s
    if m.get("walls_px"):
        m["walls_px"] = [[a - x0, b - y0, c - x0, d - y0] for a, b, c, d in m["walls_px"]]
    if m.get("annotations_px"):
        m["annotations_px"] = [[a - x0, b - y0, c - x0, d - y0] for a, b, c, d in m["annotations_px"]]
    return out, m
