"""Least-squares slopes and angles of a profile z(x) (metres): the local slope over a moving
window, the mean angle over a range, and the angle with its block-jackknife error. Pure NumPy."""
from __future__ import annotations

import math

import numpy as np

from .segmentation import ProfileError

def local_slope(x, z, window_m: float) -> np.ndarray:
    """Local slope dz/dx at each point: least-squares line over the points within
    ``window_m / 2`` of it (NaN points ignored; NaN where fewer than 3 points)."""
    x = np.asarray(x, float)
    z = np.asarray(z, float)
    ok = np.isfinite(x) & np.isfinite(z)
    out = np.full(x.shape, np.nan)
    xs, zs = x[ok], z[ok]
    order = np.argsort(xs)
    xs, zs = xs[order], zs[order]
    half = 0.5 * float(window_m)
    lo = np.searchsorted(xs, xs - half, side="left")
    hi = np.searchsorted(xs, xs + half, side="right")
    cx = np.concatenate([[0.0], np.cumsum(xs)])
    cz = np.concatenate([[0.0], np.cumsum(zs)])
    cxx = np.concatenate([[0.0], np.cumsum(xs * xs)])
    cxz = np.concatenate([[0.0], np.cumsum(xs * zs)])
    n = hi - lo
    sx, sz, sxx, sxz = cx[hi] - cx[lo], cz[hi] - cz[lo], cxx[hi] - cxx[lo], cxz[hi] - cxz[lo]
    den = n * sxx - sx * sx
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = np.where((n >= 3) & (den > 0), (n * sxz - sx * sz) / den, np.nan)
    res = np.full(xs.shape, np.nan)
    res[order] = slope
    out[np.nonzero(ok)[0]] = res
    return out


def _line_fit(x, z, x_range=None):
    x = np.asarray(x, float)
    z = np.asarray(z, float)
    ok = np.isfinite(x) & np.isfinite(z)
    if x_range is not None:
        a, b = sorted(float(v) for v in x_range)
        ok &= (x >= a) & (x <= b)
    if ok.sum() < 2:
        raise ProfileError("fewer than 2 profile points in the fit range")
    slope, intercept = np.polyfit(x[ok], z[ok], 1)
    return float(slope), float(intercept), int(ok.sum())


def mean_slope_angle(x, z, x_range=None) -> float:
    """Angle in degrees of the least-squares line z = a + b x over ``x_range`` (all finite
    points when None): atan(b), positive when the surface rises to the right."""
    slope, _, _ = _line_fit(x, z, x_range)
    return math.degrees(math.atan(slope))


def angle_with_error(x, z, blocks: int = 10):
    """(angle, standard error) in degrees of the least-squares line through the points (x, z).

    The error is the delete-one-block jackknife over ``blocks`` runs of consecutive points (in
    x): neighbouring points of a profile are not independent (a bead spans many columns), and
    the jackknife over blocks longer than a bead carries that correlation, where the textbook
    standard error of the slope would not."""
    x = np.asarray(x, float)
    z = np.asarray(z, float)
    order = np.argsort(x)
    x, z = x[order], z[order]
    theta = math.degrees(math.atan(np.polyfit(x, z, 1)[0]))
    k = min(int(blocks), len(x) // 4)
    if k < 3:
        return theta, float("nan")
    parts = np.array_split(np.arange(len(x)), k)
    est = []
    for part in parts:
        keep = np.ones(len(x), bool)
        keep[part] = False
        est.append(math.degrees(math.atan(np.polyfit(x[keep], z[keep], 1)[0])))
    est = np.array(est)
    return theta, float(math.sqrt((k - 1) / k * np.sum((est - est.mean()) ** 2)))
