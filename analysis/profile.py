"""Surface profile of a granular bed from a side view (render or photograph), in metres.

Pure NumPy / OpenCV. The pipeline is

1. :func:`foreground_mask` -- per-pixel contrast against a *background model*: a colour
   estimated from the image border (or given, or read from the metadata key
   ``background_bgr``), refined as a low-order 2D polynomial per channel fitted over the
   pixels classified as background, so that a smooth lighting gradient is absorbed;
   threshold by Otsu on the contrast with a noise floor.
2. :func:`segment_material` -- the granular material: background is what is connected to
   the top edge of the image; holes (gaps between particles, layers whose colour is close to
   the background) are filled; specks and particles flying above the bed are dropped.
3. :func:`surface_profile` -- per image column the first material row from the top, refined
   to sub-pixel by the area under the grey-level transition, converted to metres with the
   image metadata (:mod:`analysis.imagemeta`) or a plain scale.
4. :func:`local_slope`, :func:`mean_slope_angle` -- least-squares slopes (:mod:`analysis.slopes`).

:func:`profile_image` chains all of it for an image file; the ``taichi-dem profile`` command
(:mod:`taichi_dem.app.commands`) prints its result.
"""
from __future__ import annotations

import csv
import math
import os

import numpy as np

from .imagemeta import read_meta
from .walls import crop, remove_walls, wall_mask
from .slopes import _line_fit, angle_with_error, local_slope, mean_slope_angle  # noqa: F401 (re-exported)
from .segmentation import (ProfileError, _as_bgr_float, _contrast, _cv2, estimate_background_color,  # noqa: F401
                           fit_background_model, foreground_mask, segment_material)

__all__ = ["estimate_background_color", "fit_background_model", "foreground_mask", "segment_material",
           "surface_profile", "local_slope", "mean_slope_angle", "profile_image", "write_profile_outputs",
           "overlay_profiles", "to_jsonable", "read_image", "resolve_scale", "ProfileError"]


def _scale_meta(meta_or_scale, height: int) -> dict:
    if isinstance(meta_or_scale, dict):
        if "metres_per_pixel" not in meta_or_scale:
            raise ProfileError("image metadata has no metres_per_pixel")
        m = dict(meta_or_scale)
        m.setdefault("left_m", 0.0)
        m.setdefault("top_m", height * float(m["metres_per_pixel"]))
        return m
    s = float(meta_or_scale)
    if not s > 0:
        raise ProfileError(f"scale must be > 0 metres per pixel, got {meta_or_scale}")
    # plain scale: x = 0 at the left edge, z = 0 at the bottom edge of the image
    return {"metres_per_pixel": s, "left_m": 0.0, "top_m": height * s}


def _subpixel_edges(rows: np.ndarray, image: np.ndarray, model: np.ndarray, window: int,
                    max_shift: float) -> np.ndarray:
    """Sub-pixel edge (pixel-edge coordinates, 0 = top of row 0) per column by the area method.

    Along each column the fraction of material f(v) = <I - B, M - B> / |M - B|^2 is the
    projection of the colour on the line from the local background B (model) to the local
    material colour M (median of 3 pixels just below the transition). For any monotone
    blurred step the edge lies at  a + sum_{v=a}^{b-1} (1 - f(v))  with a, b the window
    bounds. The window starts at the half-contrast crossing below the mask edge and is
    re-centred on the estimate until it moves by less than a pixel. An estimate more than
    ``max_shift`` pixels from the mask's edge (a textured or shadowed background misleads the
    colour transition) is dropped: the mask's edge stays.
    """
    h, w = image.shape[:2]
    contrast = _contrast(image, model, 1.0)
    out = rows.astype(np.float64).copy()
    for u in np.nonzero(rows >= 0)[0]:
        r0 = int(rows[u])
        seg = contrast[r0:r0 + 12, u]
        if len(seg) < 4:
            continue
        # first row whose contrast reaches half of that 3 rows further down (the first plateau:
        # a thin layer of weakly contrasted material above a strong one is not skipped)
        hit = np.nonzero(seg[:-3] >= 0.5 * seg[3:])[0]
        r = r0 + int(hit[0]) if len(hit) else r0
        for _ in range(4):
            e = _area_edge(image[:, u], model[:, u], r, window, h)
            if e is None or abs(e - r0) > max_shift:
                break
            out[u] = e
            if abs(e - r) < 1.0:
                break
            r = int(round(e))
    return out


def _area_edge(col_img, col_bg, r, window, h, below=3):
    a, b = r - window, r + below
    if a < 0 or b + 3 > h:
        return None
    col = col_img[a:b + 3].astype(np.float64)
    bgc = col_bg[a:b].astype(np.float64)
    m = np.median(col[-3:], axis=0)  # rows b .. b+2: inside the material
    d = m - bgc
    den = (d * d).sum(axis=1)
    if np.min(den) < 25.0:  # material colour too close to the background: no refinement
        return None
    f = ((col[:b - a] - bgc) * d).sum(axis=1) / den
    f = np.clip(f, -0.5, 1.5)
    return a + float(np.sum(1.0 - f))


def surface_profile(mask, meta_or_scale, image=None, background_model=None, window: int = 5,
                    subpixel: bool = True, max_shift=None) -> dict:
    """Top surface of the material per image column.

    ``mask``: bool (H, W) from :func:`segment_material`. ``meta_or_scale``: the image
    metadata dict (:mod:`analysis.imagemeta`) or metres per pixel (then x = 0 at the left
    edge and z = 0 at the bottom edge). With ``image`` and ``background_model`` (the
    ``model`` of ``segment_material(..., return_info=True)``) the edge is refined to
    sub-pixel from the colour transition. Returns a dict of arrays, one entry per column:
    ``x``, ``z`` (metres, NaN where the column has no material), ``u`` (column index),
    ``v_edge`` (edge position in pixel-edge coordinates: z = top_m - v_edge * s), and
    ``metres_per_pixel``.
    """
    mask = np.asarray(mask, bool)
    h, w = mask.shape
    meta = _scale_meta(meta_or_scale, h)
    s = float(meta["metres_per_pixel"])
    has = mask.any(axis=0)
    rows = np.where(has, np.argmax(mask, axis=0), -1)
    edge = rows.astype(np.float64)
    if subpixel and image is not None and background_model is not None:
        edge = _subpixel_edges(rows, _as_bgr_float(image), np.asarray(background_model, np.float32), window,
                               3.0 * window if max_shift is None else float(max_shift))
    edge = np.where(has, edge, np.nan)
    u = np.arange(w)
    x = meta["left_m"] + (u + 0.5) * s
    z = meta["top_m"] - edge * s
    return {"x": x, "z": z, "u": u, "v_edge": edge, "metres_per_pixel": s}


# ----------------------------------------------------------------------------------------------
# image files, outputs, CLI
# ----------------------------------------------------------------------------------------------

def read_image(path: str) -> np.ndarray:
    cv2 = _cv2()
    if not os.path.isfile(path):
        raise ProfileError(f"cannot read image {path}: no such file")
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise ProfileError(f"cannot read image {path}: not an image OpenCV can decode")
    return img


def resolve_scale(path: str, img: np.ndarray, scale, meta, width_m=None, points=None):
    """Metres per pixel (a float) or the image metadata (a dict), from, in this order: ``scale``
    (m/px), ``width_m`` (the image -- already cropped to the region of interest -- spans that
    many metres horizontally: crop to the container's inner walls), ``points`` ((u0, v0, u1, v1,
    D): two pixels D metres apart), the metadata."""
    given = [v is not None for v in (scale, width_m, points)]
    if sum(given) > 1:
        raise ProfileError("give one of --scale, --width-m and --scale-points")
    if scale is not None:
        if not float(scale) > 0:
            raise ProfileError(f"--scale must be > 0 metres per pixel, got {scale}")
        return float(scale)
    if width_m is not None:
        if not float(width_m) > 0:
            raise ProfileError(f"--width-m must be > 0 metres, got {width_m}")
        return float(width_m) / img.shape[1]
    if points is not None:
        u0, v0, u1, v1, d = (float(t) for t in points)
        px = math.hypot(u1 - u0, v1 - v0)
        if not (d > 0 and px >= 2):
            raise ProfileError("--scale-points needs two points at least 2 pixels apart and a distance > 0 m")
        return d / px
    if meta is not None and "metres_per_pixel" in meta:
        return meta
    raise ProfileError(f"no pixel scale for {path}: the image has no taichi-dem metadata; pass --scale "
                       "METRES_PER_PIXEL, --width-m (the width of the image or --roi in metres) or "
                       "--scale-points u0,v0,u1,v1,METRES")


def _warnings(mask, edge, wall_cols, meta=None) -> list:
    """What makes the profile doubtful, in words (empty when nothing does)."""
    out = []
    h, w = mask.shape
    segs = np.asarray((meta or {}).get("walls_px") or [], float).reshape(-1, 4)
    if len(segs):  # the container's span, not the image's, is where a surface is expected
        w = max(1, int(min(w, segs[:, [0, 2]].max() + 1) - max(0, segs[:, [0, 2]].min())))
    has = np.isfinite(edge)
    top = has & (edge < 1.5)
    if top.sum() > 0.05 * w:
        out.append(f"material reaches the top of the image in {int(top.sum())} columns: the background "
                   "may have been taken for material (try --roi, --background-color or --material-color)")
    if mask.mean() > 0.9:
        out.append("over 90 % of the image is taken for material (try --background-color B,G,R or --roi)")
    if has.sum() < 0.2 * w:
        out.append(f"only {int(has.sum())} of {w} columns have a surface (try --roi around the material)")
    if wall_cols > 0.2 * max(has.sum() + wall_cols, 1):
        out.append(f"{wall_cols} columns left out where the surface meets a drawn wall or coil")
    return out


def analyze_profile(image, meta_or_scale, x_range=None, background=None, meta=None, material=None,
                    shadows=None, **kwargs) -> dict:
    """:func:`profile_image` on an image array.

    ``meta`` (the image metadata) supplies ``background_bgr`` and the container's lines
    (``walls_px``, :mod:`analysis.walls`: painted over before the segmentation, and the columns
    where the surface meets one are left out). ``material``: BGR colour(s) of the material
    (:func:`foreground_mask`). ``shadows``: tolerate shadows and light on the background
    (default: for images without metadata, photographs; taichi-dem's renders have no shadows); then
    the sub-pixel refinement may move the mask's edge by 2.5 pixels at most.
    """
    img = np.asarray(image)
    if meta is None and isinstance(meta_or_scale, dict):
        meta = meta_or_scale
    if background is None and meta is not None and meta.get("background_bgr") is not None:
        background = meta["background_bgr"]
    if shadows is None:
        shadows = meta is None
    walls = np.zeros(img.shape[:2], bool)
    if img.ndim == 3 and meta is not None:
        img, walls = remove_walls(img, meta)
    mask, info = segment_material(img, background=background, return_info=True, material=material,
                                  shadows=shadows, **kwargs)
    if not mask.any():
        raise ProfileError("no granular material found in the image: try --material-color B,G,R (a bead's "
                           "colour), --background-color B,G,R or --roi x0,y0,x1,y1 around the material")
    prof = surface_profile(mask, meta_or_scale, image=img, background_model=info["model"],
                           max_shift=2.5 if shadows else None)
    x, z, edge = prof["x"], prof["z"], prof["v_edge"].copy()
    n_wall = 0
    if walls.any():
        # a surface edge near a flat line (a wall's top, a coil's crest) may be the line's, painted
        # over: that column is left out; a steep line (a side wall, a coil's flank) crosses the surface
        # and the edge beside it stands
        near = wall_mask(meta, img.shape, margin_px=3, flat_only=True) if meta.get("walls_px") else \
            _cv2().dilate(walls.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        cols = np.nonzero(np.isfinite(edge))[0]
        rows = np.clip(np.floor(edge[cols]).astype(int), 0, img.shape[0] - 1)
        bad = cols[near[rows, cols]]
        n_wall = len(bad)
        z = z.copy()
        z[bad] = np.nan
        edge[bad] = np.nan
    try:
        slope, intercept, n = _line_fit(x, z, x_range)
    except ProfileError:
        raise ProfileError("no material profile inside the x range" if x_range is not None
                           else "no material profile found: try --roi or --material-color") from None
    ok = np.isfinite(z) & np.isfinite(x)
    if x_range is not None:
        ok &= (x >= min(x_range)) & (x <= max(x_range))
    angle, err = angle_with_error(x[ok], z[ok])
    width = np.nanmax(x) - np.nanmin(x)
    result = {
        "x": x, "z": z, "u": prof["u"], "v_edge": edge,
        "angle_deg": angle, "angle_err_deg": err, "slope": slope, "intercept_m": intercept,
        "n_points": n, "x_range": list(map(float, x_range)) if x_range is not None else None,
        "metres_per_pixel": prof["metres_per_pixel"],
        "local_slope": local_slope(x, z, max(0.05 * width, 5 * prof["metres_per_pixel"])),
        "background_bgr": info["background_bgr"], "threshold": info["threshold"],
        "warnings": _warnings(mask, edge, n_wall, meta), "n_wall_columns": n_wall, "mask": mask,
    }
    return result


def profile_image(path: str, scale=None, x_range=None, background=None, roi=None, width_m=None,
                  scale_points=None, **kwargs) -> dict:
    """Surface profile and mean slope angle of a side-view image file.

    ``roi`` (x0, y0, x1, y1) pixels: analyse that part only. The scale: ``scale`` (metres per
    pixel), ``width_m`` or ``scale_points`` (see :func:`resolve_scale`) override the image
    metadata; without metadata one is required (``ProfileError``, a ``ValueError``, otherwise).
    ``x_range`` (A, B) in metres limits the mean-angle fit. ``background``: BGR colour; default
    the metadata ``background_bgr`` or an estimate from the top rows; other keywords go to
    :func:`analyze_profile`. Returns a dict: ``x``, ``z`` (arrays per column, metres, NaN
    without material), ``angle_deg`` (least-squares line, positive rising to the right) and
    ``angle_err_deg`` (its standard error), ``slope``, ``local_slope`` (per column),
    ``n_points``, ``metres_per_pixel``, ``u``, ``v_edge`` (pixel coordinates of the profile,
    in the region of interest), ``background_bgr``, ``warnings`` (list of str), ``mask``, ``image``.
    """
    img = read_image(path)
    meta = read_meta(path)
    if roi is not None:
        img, meta = crop(img, meta, roi)
    ms = resolve_scale(path, img, scale, meta, width_m, scale_points)
    res = analyze_profile(img, ms, x_range=x_range, background=background, meta=meta, **kwargs)
    res["image"] = path
    res["roi"] = list(roi) if roi is not None else None
    res["scale_source"] = "metadata" if isinstance(ms, dict) else "argument"
    return res


def to_jsonable(result: dict) -> dict:
    """The JSON-friendly part of a :func:`profile_image` result (NaN -> null, no mask)."""
    out = {}
    for k, v in result.items():
        if k in ("mask", "u", "v_edge", "image_array"):
            continue
        if isinstance(v, np.ndarray):
            v = [None if not np.isfinite(t) else float(t) for t in v.tolist()]
        elif isinstance(v, float) and not math.isfinite(v):
            v = None
        out[k] = v
    return out


def write_profile_outputs(result: dict, csv_path=None, overlay_png_path=None, image=None) -> None:
    """Write the profile as CSV (columns x_m, z_m, slope; only columns with material) and/or an
    overlay PNG: the profile drawn in red on ``image`` (array or path; default the result's
    ``image``)."""
    x, z = np.asarray(result["x"], float), np.asarray(result["z"], float)
    slope = result.get("local_slope")
    if slope is None:
        slope = local_slope(x, z, 10 * result.get("metres_per_pixel", 1.0))
    ok = np.isfinite(z)
    if csv_path:
        with open(csv_path, "w", newline="") as f:
            wr = csv.writer(f)
            wr.writerow(["x_m", "z_m", "slope"])
            for xi, zi, si in zip(x[ok], z[ok], np.asarray(slope)[ok]):
                wr.writerow([f"{xi:.6g}", f"{zi:.6g}", "" if not np.isfinite(si) else f"{si:.6g}"])
    if overlay_png_path:
        cv2 = _cv2()
        if image is None:
            image = result.get("image")
        img = read_image(image) if isinstance(image, str) else np.asarray(image).copy()
        if img.ndim == 2:
            img = cv2.cvtColor(img.astype(np.uint8), cv2.COLOR_GRAY2BGR)
        img = np.ascontiguousarray(img[:, :, :3].astype(np.uint8))
        x0, y0 = (result.get("roi") or (0, 0))[:2]  # the profile's pixels are the region of interest's
        u = np.asarray(result["u"], float) + x0
        v = np.asarray(result["v_edge"], float) + y0
        good = np.isfinite(v)
        thick = max(1, int(round(min(img.shape[:2]) / 400)))
        # draw the runs of consecutive columns as polylines, 4 fractional bits
        idx = np.nonzero(good)[0]
        if len(idx):
            runs = np.split(idx, np.nonzero(np.diff(idx) > 1)[0] + 1)
            for run in runs:
                pts = np.stack([(u[run] + 0.5) * 16, v[run] * 16], axis=1).round().astype(np.int32)
                cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, (0, 0, 255), thick, cv2.LINE_AA, shift=4)
        ok_w, buf = cv2.imencode(".png", img)
        if not ok_w:
            raise RuntimeError(f"could not encode {overlay_png_path}")
        with open(overlay_png_path, "wb") as f:
            f.write(buf.tobytes())


def overlay_profiles(profiles, out_png: str, title: str | None = None, equal_aspect: bool = True) -> None:
    """Plot several profiles ``[(label, x, z), ...]`` (metres) in one figure saved as ``out_png``
    (like thesis Fig 5.4-5.6: one curve per stage). Needs matplotlib."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("overlay_profiles needs matplotlib: pip install taichi-dem[plot]") from e
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, x, z in profiles:
        ax.plot(np.asarray(x, float), np.asarray(z, float), label=str(label), lw=1.2)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    if equal_aspect:
        ax.set_aspect("equal", adjustable="datalim")
    if title:
        ax.set_title(title)
    if len(profiles) > 1 or (profiles and profiles[0][0]):
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
