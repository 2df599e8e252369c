"""Angle of repose of a conical heap (thesis §5.4, Fig 5.7): from a side-view image or from
particle positions. Pure NumPy / OpenCV.

Both flanks are fitted by least-squares lines over a robust band of heights,
``lo`` to ``hi`` of the heap height above its foot, which leaves out the rounded apex and the
base (where the heap meets the pedestal edge or the floor); the angle is the mean of the two
flank angles. From positions the top surface z(rho) (rho: distance to the heap axis) of the
surface particles is fitted over a band of rho instead.
"""
from __future__ import annotations

import math

import numpy as np

from .profile import ProfileError, analyze_profile, angle_with_error, read_image, resolve_scale
from .imagemeta import read_meta

__all__ = ["flank_angles", "heap_flanks", "heap_angle_from_image", "heap_angle_from_positions"]


def _fit(x, z):
    """Least-squares line with one round of 3-sigma outlier rejection: (slope, intercept, n)."""
    b, a = np.polyfit(x, z, 1)
    res = z - (a + b * x)
    sd = res.std()
    keep = np.abs(res) <= 3 * sd + 1e-15
    if keep.sum() >= 3 and keep.sum() < len(x):
        b, a = np.polyfit(x[keep], z[keep], 1)
    return float(b), float(a), int(keep.sum())


def _walk(z, start, step, jump, max_gap=6):
    """Indices from ``start`` outward (``step`` = -1 or +1) while the profile stays finite and
    continuous (no jump larger than ``jump`` between neighbouring columns)."""
    idx = [start]
    i = start
    n = len(z)
    while 0 <= i + step < n:
        j = i + step
        while 0 <= j + step < n and not np.isfinite(z[j]) and abs(j - i) < max_gap:
            j += step  # a few columns left out (a wall line at the surface) do not end the flank
        if not np.isfinite(z[j]) or abs(z[j] - z[i]) > jump:
            break
        idx.append(j)
        i = j
    return np.array(idx)


def flank_angles(x, z, lo: float = 0.2, hi: float = 0.8, base_z=None, apex_x=None, jump=None) -> dict:
    """Angles of the left and right flanks of a heap profile z(x) (per image column, NaN where
    no material), in degrees.

    The apex is the mean x of the points within 2 % of the heap height below the top (or
    ``apex_x``). From there each flank is followed outward while the profile is continuous
    (a drop larger than ``jump``, default 6 column widths, ends it -- the pedestal edge); its
    foot is its lowest point (or ``base_z``). Each flank is fitted over heights between
    ``lo`` and ``hi`` of (top - foot) above the foot. Returns ``angle_deg`` (mean of the two
    flanks), ``left_deg``, ``right_deg``, ``apex_x``, ``apex_z``, ``base_z`` (left, right),
    ``n_left``, ``n_right``, ``left_fit``/``right_fit`` (slope, intercept).
    """
    x = np.asarray(x, float)
    z = np.asarray(z, float)
    ok = np.isfinite(x) & np.isfinite(z)
    if ok.sum() < 10:
        raise ProfileError("heap profile has fewer than 10 points")
    dx = float(np.nanmedian(np.abs(np.diff(x))))
    if jump is None:
        jump = 6 * dx
    ztop = float(np.nanmax(z))
    i_top = int(np.nanargmax(z))
    # provisional foot for the apex tolerance: lowest point of the continuous run around the top
    run = np.concatenate([_walk(z, i_top, -1, jump)[::-1], _walk(z, i_top, +1, jump)[1:]])
    hgt = ztop - float(np.min(z[run]))
    if apex_x is None:
        near = run[z[run] >= ztop - 0.02 * hgt]
        apex_x = float(np.mean(x[near]))
    i_apex = int(run[np.argmin(np.abs(x[run] - apex_x))])
    out = {"apex_x": float(apex_x), "apex_z": ztop}
    bases = []
    for side, step in (("left", -1), ("right", +1)):
        idx = _walk(z, i_apex, step, jump)
        zb = float(np.min(z[idx])) if base_z is None else float(base_z)
        h = ztop - zb
        if h <= 0:
            raise ProfileError(f"{side} flank of the heap has no height")
        sel = idx[(z[idx] >= zb + lo * h) & (z[idx] <= zb + hi * h)]
        if len(sel) < 3:
            raise ProfileError(f"{side} flank of the heap has fewer than 3 points in the fit band")
        b, a, n = _fit(x[sel], z[sel])
        out[f"{side}_deg"] = math.degrees(math.atan(abs(b)))
        out[f"{side}_err_deg"] = angle_with_error(x[sel], z[sel])[1]
        out[f"{side}_fit"] = (b, a)
        out[f"n_{side}"] = n
        bases.append(zb)
    out["base_z"] = bases
    out["angle_deg"] = 0.5 * (out["left_deg"] + out["right_deg"])
    out["angle_err_deg"] = 0.5 * math.hypot(out["left_err_deg"], out["right_err_deg"])
    return out


def heap_flanks(x, z, min_angle_deg: float = 3.0, **kwargs):
    """:func:`flank_angles` of a profile when it is a heap, else None.

    A heap: its top lies inside the middle 70 % of the profile's span, both flanks fall from it
    by at least 6 % of the span at more than ``min_angle_deg``, and the tent of the two flank
    lines over the foot, max(min(left, right), foot), fits the profile better than one straight
    line (smaller RMS residual). A flank ends at a drop of 15 % of the span (``jump``). A flat or inclined bed with bumps fails the last test (lines
    fitted to a bump's sides miss the rest of the bed)."""
    x = np.asarray(x, float)
    z = np.asarray(z, float)
    ok = np.isfinite(x) & np.isfinite(z)
    if ok.sum() < 20:
        return None
    xa, xb = float(x[ok].min()), float(x[ok].max())
    span = xb - xa
    kwargs.setdefault("jump", 0.15 * span)  # a bead's silhouette steps the profile, a pedestal's edge more
    try:
        fl = flank_angles(x, z, **kwargs)
    except ProfileError:
        return None
    if not (xa + 0.15 * span < fl["apex_x"] < xb - 0.15 * span):
        return None
    (bl, al), (br, ar) = fl["left_fit"], fl["right_fit"]
    if not (bl > 0 > br and min(fl["left_deg"], fl["right_deg"]) >= min_angle_deg):
        return None
    if fl["apex_z"] - max(fl["base_z"]) < 0.06 * span:
        return None
    tent = np.maximum(np.minimum(al + bl * x[ok], ar + br * x[ok]), min(fl["base_z"]))
    slope, icpt = np.polyfit(x[ok], z[ok], 1)
    rms_tent = float(np.sqrt(np.mean((z[ok] - tent) ** 2)))
    rms_line = float(np.sqrt(np.mean((z[ok] - icpt - slope * x[ok]) ** 2)))
    if not rms_tent < rms_line:
        return None
    fl["rms_tent_m"], fl["rms_line_m"] = rms_tent, rms_line
    return fl


def heap_angle_from_image(image, meta_or_scale=None, background=None, lo: float = 0.2, hi: float = 0.8,
                          **kwargs) -> dict:
    """Angle of repose from a side view of a heap: an image array (``meta_or_scale``: metadata
    dict or metres per pixel) or a file path (scale from its metadata unless given).

    Returns :func:`flank_angles`' dict plus ``x``, ``z`` (the profile, metres).
    """
    meta = None
    if isinstance(image, str):
        path = image
        image = read_image(path)
        meta = read_meta(path)
        scale = meta_or_scale if not isinstance(meta_or_scale, dict) else None
        meta_or_scale = meta_or_scale if isinstance(meta_or_scale, dict) else resolve_scale(path, image, scale, meta)
    elif meta_or_scale is None:
        raise ProfileError("heap image without a pixel scale: pass metadata or metres per pixel")
    if isinstance(meta_or_scale, dict):
        meta = meta_or_scale
    prof = analyze_profile(image, meta_or_scale, background=background, meta=meta, **kwargs)
    res = flank_angles(prof["x"], prof["z"], lo=lo, hi=hi)
    res["x"], res["z"] = prof["x"], prof["z"]
    return res


def heap_angle_from_positions(positions, radii, center=(0.0, 0.0), axis: int = 2, cell=None,
                              lo: float = 0.2, hi: float = 0.8, base_radius=None) -> dict:
    """Angle of repose of a heap of spheres from their positions.

    ``positions`` (N, 3), ``radii`` (N,) or scalar, ``center``: the heap axis in the two
    horizontal coordinates, ``axis``: the vertical coordinate index. The horizontal plane is
    cut into square cells of side ``cell`` (default 2 median radii); in each the particle with
    the highest top (z + r) is a surface particle. Its top is fitted against its distance rho
    to the axis by a line over ``lo * R <= rho <= hi * R`` (R = ``base_radius`` or the
    largest rho of the particles), leaving out the apex and the rim; the angle is
    atan(-slope). Returns ``angle_deg``, ``slope``, ``intercept``, ``n_surface``, ``n_fit``,
    ``rho``, ``z_top`` (the surface particles), ``R``.
    """
    p = np.asarray(positions, float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 10:
        raise ValueError("positions must be (N, 3) with N >= 10")
    r = np.broadcast_to(np.asarray(radii, float), (len(p),))
    hz = [i for i in range(3) if i != axis]
    h = p[:, hz] - np.asarray(center, float)[None, :]
    rho = np.hypot(h[:, 0], h[:, 1])
    top = p[:, axis] + r
    if cell is None:
        cell = 2.0 * float(np.median(r))
    ij = np.floor(h / cell).astype(np.int64)
    key = (ij[:, 0] - ij[:, 0].min()) * (ij[:, 1].max() - ij[:, 1].min() + 1) + (ij[:, 1] - ij[:, 1].min())
    order = np.lexsort((-top, key))  # by cell, highest top first
    first = np.ones(len(order), bool)
    first[1:] = key[order][1:] != key[order][:-1]
    surf = order[first]
    R = float(base_radius) if base_radius is not None else float(rho.max())
    sel = surf[(rho[surf] >= lo * R) & (rho[surf] <= hi * R)]
    if len(sel) < 5:
        raise ValueError("too few surface particles in the fit band")
    b, a, n = _fit(rho[sel], top[sel])
    return {"angle_deg": math.degrees(math.atan(-b)), "slope": b, "intercept": a, "n_surface": int(len(surf)),
            "n_fit": n, "rho": rho[surf], "z_top": top[surf], "R": R}
